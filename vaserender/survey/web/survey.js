/* vaserender web survey: a 4-alternative forced-choice session that runs from file://
   or any static host. Settings and items come from config.js (window.VASE_SURVEY).
   URL parameters: participant=CODE, seed=N (a fixed session seed, for testing). */
(function () {
  "use strict";
  var C = window.VASE_SURVEY;
  var POS = ["A", "B", "C", "D"];
  var params = new URLSearchParams(window.location.search);
  var $ = function (id) { return document.getElementById(id); };

  /* The session's random numbers: vaserender.survey.prng.SessionRandom, the same
     integer recipe, so a session is reproducible in Python from its seed. A 32-bit
     Weyl counter, each value hashed to 32 bits; below(k) = floor(value * k / 2^32). */
  function SessionRandom(seed) {
    var state = seed >>> 0;
    function next() {
      state = (state + 0x9E3779B9) >>> 0;
      var z = state;
      z = Math.imul(z ^ (z >>> 16), 0x21F0AAAD) >>> 0;
      z = Math.imul(z ^ (z >>> 15), 0x735A2D97) >>> 0;
      return (z ^ (z >>> 15)) >>> 0;
    }
    function below(k) { return Math.floor(next() * k / 4294967296); }
    return {
      below: below,
      shuffle: function (a) {  // Fisher-Yates from the end, on a copy
        a = a.slice();
        for (var i = a.length - 1; i > 0; i--) { var j = below(i + 1); var t = a[i]; a[i] = a[j]; a[j] = t; }
        return a;
      },
      draw: function (a, k) {  // k distinct members: the first k steps of Fisher-Yates from the front
        a = a.slice();
        for (var j = 0; j < k; j++) { var r = j + below(a.length - j); var t = a[j]; a[j] = a[r]; a[r] = t; }
        return a.slice(0, k);
      }
    };
  }
  function newSeed() {
    if (window.crypto && window.crypto.getRandomValues) {
      var a = new Uint32Array(1); window.crypto.getRandomValues(a); return a[0];
    }
    return Math.floor(Math.random() * 4294967296);
  }
  var sessionSeed = params.has("seed") ? (parseInt(params.get("seed"), 10) >>> 0) : newSeed();
  var random = SessionRandom(sessionSeed);
  function text(id) { var t = document.getElementById(id); return t ? t.innerHTML : ""; }

  var n = C.items.length;
  var points = new Array(n).fill(0), tests = new Array(n).fill(0);
  var total = C.trials + C.attention.length;
  var all = Array.from({ length: n }, function (_, i) { return i; });
  // balanced mode: the kit's trials in a random order
  var balanced = C.design === "balanced" ? random.shuffle(C.balanced) : [];
  var state = { participant: "", education: "", index: 0, rows: [], shown: null, start: 0 };

  /* SPEC §8, as vaserender.survey.design.adaptive_choose draws it: the anchor is one of
     the items with the fewest tests; the other 3 are drawn from the smallest window of
     points around it that holds 4 items. */
  function adaptiveTrial() {
    var least = Math.min.apply(null, tests);
    var fewest = all.filter(function (i) { return tests[i] === least; });
    var anchor = fewest[random.below(fewest.length)];
    var s = points[anchor];
    var dist = all.map(function (i) { return Math.abs(points[i] - s); }).sort(function (a, b) { return a - b; });
    var q = Math.ceil(dist[3]);
    var near = all.filter(function (i) { return i !== anchor && Math.abs(points[i] - s) <= q; });
    return [anchor].concat(random.draw(near, 3));
  }
  function nextItems(isCheck) {
    if (isCheck) return random.draw(all, 4);
    if (C.design === "balanced") {
      var t = balanced[state.scored % balanced.length];
      return t.map(function (id) { return C.index[id]; });
    }
    return adaptiveTrial();
  }
  state.scored = 0;

  function show(id) {
    ["consent", "background", "instructions", "trial", "done"].forEach(function (p) { $(p).hidden = p !== id; });
  }

  function nextTrial() {
    if (state.index >= total) { finish(); return; }
    var number = state.index + 1;
    var check = C.attention.indexOf(number) >= 0 ? POS[random.below(4)] : "";
    var shown = random.shuffle(nextItems(!!check));
    state.shown = { items: shown, check: check, number: number };
    $("progress-bar").style.width = (100 * state.index / total) + "%";
    $("progress-text").textContent = "Screen " + number + " of " + total;
    var prompt = $("prompt");
    prompt.textContent = check ? "Attention check: please choose the vase in position " + check + "." : "Which vase do you like best?";
    prompt.className = check ? "check" : "";
    var box = $("choices");
    box.innerHTML = "";
    var pending = shown.length;
    shown.forEach(function (item, slot) {
      var b = document.createElement("button");
      b.type = "button"; b.className = "choice"; b.dataset.position = POS[slot]; b.dataset.id = C.items[item].id;
      b.disabled = true;
      var img = document.createElement("img");
      img.alt = "vase " + POS[slot];
      img.onload = img.onerror = function () { if (--pending === 0) ready(); };
      img.src = C.items[item].src;
      var label = document.createElement("span"); label.textContent = POS[slot];
      b.appendChild(img); b.appendChild(label);
      b.addEventListener("click", function () { choose(slot); });
      box.appendChild(b);
    });
  }
  function ready() {
    Array.prototype.forEach.call(document.querySelectorAll(".choice"), function (b) { b.disabled = false; });
    state.start = performance.now();
    $("choices").dataset.ready = String(state.shown.number);
  }
  function choose(slot) {
    var t = state.shown;
    if (!t || state.start === 0) return;
    var ms = Math.round(performance.now() - state.start);
    state.start = 0;
    var ids = t.items.map(function (i) { return C.items[i].id; });
    if (!t.check) {
      t.items.forEach(function (i) { points[i] -= 1; tests[i] += 1; });
      points[t.items[slot]] += 4;
      state.scored += 1;
    }
    state.rows.push([state.participant, C.kit_id, sessionSeed, C.design, state.education, t.number,
      ids[0], ids[1], ids[2], ids[3], POS[slot], ids[slot], ms, t.check, t.check ? String(POS[slot] === t.check) : ""]);
    state.index += 1;
    nextTrial();
  }
  function csvField(v) {
    v = String(v);
    return /[",\n\r]/.test(v) ? '"' + v.replace(/"/g, '""') + '"' : v;
  }
  function csv() {
    var header = ["participant", "kit_id", "session_seed", "design", "design_education", "trial", "item_A", "item_B",
      "item_C", "item_D", "chosen_position", "chosen_id", "response_ms", "attention_check", "attention_passed"];
    return [header].concat(state.rows).map(function (r) { return r.map(csvField).join(","); }).join("\r\n") + "\r\n";
  }
  function finish() {
    $("progress-bar").style.width = "100%";
    show("done");
  }
  function download() {
    var blob = new Blob([csv()], { type: "text/csv" });
    var a = document.createElement("a");
    a.href = URL.createObjectURL(blob);
    a.download = "vase-survey-" + state.participant.replace(/[^A-Za-z0-9_-]/g, "_") + ".csv";
    document.body.appendChild(a); a.click(); a.remove();
  }

  document.title = $("title").textContent = (document.getElementById("text-title") || {}).textContent || "Vase survey";
  $("consent-body").innerHTML = text("text-consent");
  $("background-body").innerHTML = text("text-background");
  $("instructions-body").innerHTML = text("text-instructions");
  $("thanks-body").innerHTML = text("text-thanks");
  $("participant").value = params.get("participant") || ("P" + sessionSeed.toString(36));
  $("agree").addEventListener("click", function () {
    state.participant = $("participant").value.trim() || ("P" + sessionSeed.toString(36));
    show(C.background ? "background" : "instructions");
  });
  Array.prototype.forEach.call(document.querySelectorAll("input[name=education]"), function (r) {
    r.addEventListener("change", function () { $("background-next").disabled = false; });
  });
  $("background-next").addEventListener("click", function () {
    var r = document.querySelector("input[name=education]:checked");
    state.education = r ? r.value : "";
    show("instructions");
  });
  $("start").addEventListener("click", function () { show("trial"); nextTrial(); });
  $("download").addEventListener("click", download);
  document.addEventListener("keydown", function (e) {
    if ($("trial").hidden) return;
    var k = e.key.toUpperCase(), slot = POS.indexOf(k);
    if (slot < 0 && "1234".indexOf(k) >= 0) slot = parseInt(k, 10) - 1;
    if (slot >= 0) choose(slot);
  });
})();
