/* vaserender web survey: a 4-alternative forced-choice session that runs from file://
   or any static host. Settings and items come from config.js (window.VASE_SURVEY);
   every word shown comes from the <template id="text-..."> elements of index.html.
   URL parameters: PROLIFIC_PID / participant (the participant code), STUDY_ID / study,
   SESSION_ID / session (recorded with every answer), seed=N (a fixed session seed, for
   testing). The session is kept in localStorage and resumed after a reload. */
(function () {
  "use strict";
  var C = window.VASE_SURVEY;
  var POS = ["A", "B", "C", "D"];
  var PAGES = ["consent", "background", "instructions", "trial", "done"];
  var HEADER = ["participant", "kit_id", "session_seed", "design", "design_education", "trial", "item_A", "item_B",
    "item_C", "item_D", "chosen_position", "chosen_id", "response_ms", "attention_check", "attention_passed",
    "status", "image_errors", "study", "session", "prolific_pid", "answered_at"];
  var STORE = "vaserender-survey:" + C.kit_id;
  var params = new URLSearchParams(window.location.search);
  var $ = function (id) { return document.getElementById(id); };

  /* The session's random numbers: vaserender.survey.prng.SessionRandom, the same
     integer recipe, so a session is reproducible in Python from its seed. A 32-bit
     Weyl counter, each value hashed to 32 bits; below(k) = floor(value * k / 2^32).
     The state is one integer, saved with the session so a reload continues the draws. */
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
      state: function () { return state; },
      shuffle: function (a) {  // Fisher-Yates from the end, on a copy
        a = a.slice();
        for (var i = a.length - 1; i > 0; i--) { var j = below(i + 1); var t = a[i]; a[i] = a[j]; a[j] = t; }
        return a;
      },
      draw: function (a, k) {  // k distinct members: the first k steps of Fisher-Yates from the front
        a = a.slice();
        for (var j = 0; j < k; j++) { var r = j + below(a.length - j); var t = a[j]; a[j] = a[r]; a[r] = t; }
        return a.slice(0, k);
      },
      drawApart: function (a, k, groups) {  // design.draw_apart: pick a[below(len)], drop its group, repeat
        var pool = a.slice(), out = [];
        for (var j = 0; j < k; j++) {
          var pick = pool[below(pool.length)];
          out.push(pick);
          pool = pool.filter(function (i) { return groups[i] !== groups[pick]; });
        }
        return out;
      }
    };
  }
  function newSeed() {
    if (window.crypto && window.crypto.getRandomValues) {
      var a = new Uint32Array(1); window.crypto.getRandomValues(a); return a[0];
    }
    return Math.floor(Math.random() * 4294967296);
  }

  /* Texts: the inner HTML of a template, with {name} filled from vars (values escaped). */
  function escapeHtml(v) {
    return String(v).replace(/[&<>"']/g, function (c) { return "&#" + c.charCodeAt(0) + ";"; });
  }
  function T(id, vars) {
    var t = document.getElementById(id);
    var s = t ? t.innerHTML.trim() : "";
    return s.replace(/\{(\w+)\}/g, function (m, k) { return vars && k in vars ? escapeHtml(vars[k]) : m; });
  }
  function plain(id, vars) {
    var d = document.createElement("div"); d.innerHTML = T(id, vars); return d.textContent.trim();
  }

  /* The session, as saved in localStorage. */
  var n = C.items.length;
  var total = C.trials + C.attention.length;
  var all = Array.from({ length: n }, function (_, i) { return i; });
  var url = {
    participant: params.get("PROLIFIC_PID") || params.get("participant") || "",
    study: params.get("STUDY_ID") || params.get("study") || "",
    session: params.get("SESSION_ID") || params.get("session") || "",
    prolific_pid: params.get("PROLIFIC_PID") || ""
  };
  function fresh() {
    var seed = params.has("seed") ? (parseInt(params.get("seed"), 10) >>> 0) : newSeed();
    var r = SessionRandom(seed);
    // balanced mode: the kit's trials in a random order
    var balanced = C.design === "balanced" ? r.shuffle(C.balanced) : [];
    return {
      kit_id: C.kit_id, seed: seed, rng: r.state(), page: "consent", participant: "", education: "",
      url: url, index: 0, scored: 0, points: new Array(n).fill(0), tests: new Array(n).fill(0), balanced: balanced,
      current: null, rows: [], log: [], started: new Date().toISOString(), sent: false, saved: false
    };
  }
  function load() {
    try {
      var s = JSON.parse(window.localStorage.getItem(STORE) || "null");
      return s && s.kit_id === C.kit_id ? s : null;
    } catch (e) { return null; }
  }
  function save() {
    S.rng = random.state();
    try { window.localStorage.setItem(STORE, JSON.stringify(S)); } catch (e) { /* private mode: no resume */ }
  }
  var stored = load();
  var resumed = !!stored && (!url.participant || url.participant === stored.participant);
  var S = resumed ? stored : fresh();
  var random = SessionRandom(S.rng);
  function event(name, extra) {
    var e = { at: new Date().toISOString(), event: name, screen: S.current ? S.current.number : null };
    for (var k in extra || {}) e[k] = extra[k];
    S.log.push(e);
  }
  if (resumed) event("resumed", { page: S.page });

  /* SPEC §8, as vaserender.survey.design.adaptive_choose draws it: the anchor is one of
     the items with the fewest tests; the other 3 are drawn from the smallest window of
     points around it that holds 4 items (with groups: 3 other vases, one view each). */
  function adaptiveTrial() {
    var least = Math.min.apply(null, S.tests);
    var fewest = all.filter(function (i) { return S.tests[i] === least; });
    var anchor = fewest[random.below(fewest.length)];
    var s = S.points[anchor];
    var dist = function (i) { return Math.abs(S.points[i] - s); };
    if (C.groups) {
      var others = all.filter(function (i) { return C.groups[i] !== C.groups[anchor]; });
      var nearest = {};
      others.forEach(function (i) {
        var g = C.groups[i];
        nearest[g] = g in nearest ? Math.min(nearest[g], dist(i)) : dist(i);
      });
      var d = Object.keys(nearest).map(function (g) { return nearest[g]; }).sort(function (a, b) { return a - b; });
      var qg = Math.ceil(d[2]);
      var window_ = others.filter(function (i) { return dist(i) <= qg; });
      return [anchor].concat(random.drawApart(window_, 3, C.groups));
    }
    var q = Math.ceil(all.map(dist).sort(function (a, b) { return a - b; })[3]);
    var near = all.filter(function (i) { return i !== anchor && dist(i) <= q; });
    return [anchor].concat(random.draw(near, 3));
  }
  function nextItems(isCheck) {
    if (isCheck) return C.groups ? random.drawApart(all, 4, C.groups) : random.draw(all, 4);
    if (C.design === "balanced") {
      var t = S.balanced[S.scored % S.balanced.length];
      return t.map(function (id) { return C.index[id]; });
    }
    return adaptiveTrial();
  }

  function show(id) {
    S.page = id;
    PAGES.forEach(function (p) { $(p).hidden = p !== id; });
  }

  /* One screen: draw it (once: a reload shows the same screen), then render it. */
  var screen = { ready: 0, armed: false, timer: 0, failed: 0, pending: 0, pointer: null, token: 0 };
  function nextTrial() {
    if (S.index >= total) { finish(); return; }
    var number = S.index + 1;
    var check = C.attention.indexOf(number) >= 0 ? POS[random.below(4)] : "";
    var items = random.shuffle(nextItems(!!check));
    S.current = { number: number, items: items, check: check, image_errors: 0, retries: 0 };
    save();
    render();
  }
  function render() {
    var t = S.current;
    clearTimeout(screen.timer);
    screen.ready = 0; screen.armed = false; screen.failed = 0;
    $("progress-bar").style.width = (100 * S.index / total) + "%";
    $("progress-text").textContent = plain("text-progress", { n: t.number, total: total });
    var prompt = $("prompt");
    prompt.textContent = t.check ? plain("text-check", { position: t.check }) : plain("text-prompt");
    prompt.className = t.check ? "check" : "";
    $("image-error").hidden = true;
    var box = $("choices");
    box.className = "grid";  // no hover highlight until the pointer moves on this screen
    box.dataset.check = t.check;
    delete box.dataset.ready; delete box.dataset.armed;
    box.innerHTML = "";
    screen.pending = t.items.length;
    var token = ++screen.token;  // images of an earlier render of this screen no longer count
    t.items.forEach(function (item, slot) {
      var b = document.createElement("button");
      b.type = "button"; b.className = "choice"; b.dataset.position = POS[slot]; b.dataset.id = C.items[item].id;
      b.disabled = true;
      var img = document.createElement("img");
      img.alt = POS[slot];
      img.onload = function () { if (token === screen.token) loaded(true, img); };
      img.onerror = function () { if (token === screen.token) loaded(false, img); };
      img.src = C.items[item].src + (t.retries ? "?retry=" + t.retries : "");
      var label = document.createElement("span"); label.textContent = POS[slot];
      b.appendChild(img); b.appendChild(label);
      b.addEventListener("click", function () { choose(slot); });
      box.appendChild(b);
    });
  }
  function loaded(ok, img) {
    if (!ok) {
      screen.failed += 1;
      S.current.image_errors += 1;
      event("image_error", { src: img.getAttribute("src") });
    }
    if (--screen.pending > 0) return;
    if (screen.failed) { imageError(); return; }
    Array.prototype.forEach.call(document.querySelectorAll(".choice"), function (b) { b.disabled = false; });
    screen.ready = performance.now();
    $("choices").dataset.ready = String(S.current.number);
    screen.timer = setTimeout(arm, C.min_rt_ms);
    save();
  }
  function arm() {
    screen.armed = true;
    $("choices").dataset.armed = String(S.current.number);
  }
  function imageError() {
    save();
    $("image-error").hidden = false;
    $("skip").hidden = S.current.retries < 1;
    $("choices").dataset.failed = String(S.current.number);
  }
  function retry() {
    S.current.retries += 1;
    event("retry");
    delete $("choices").dataset.failed;
    save();
    render();
  }
  function record(slot, ms, status) {
    var t = S.current;
    var ids = t.items.map(function (i) { return C.items[i].id; });
    var answered = slot >= 0;
    S.rows.push([S.participant, C.kit_id, S.seed, C.design, S.education, t.number, ids[0], ids[1], ids[2], ids[3],
      answered ? POS[slot] : "", answered ? ids[slot] : "", answered ? ms : "", t.check,
      t.check && answered ? String(POS[slot] === t.check) : "", status, t.image_errors,
      S.url.study, S.url.session, S.url.prolific_pid, new Date().toISOString()]);
    if (!t.check) {
      if (answered) {
        t.items.forEach(function (i) { S.points[i] -= 1; S.tests[i] += 1; });
        S.points[t.items[slot]] += 4;
      }
      S.scored += 1;
    }
    S.index += 1;
    S.current = null;
    save();
    nextTrial();
  }
  function choose(slot) {
    if (S.page !== "trial" || !S.current || !screen.ready || !screen.armed) return;
    var ms = Math.round(performance.now() - screen.ready);
    screen.ready = 0;
    record(slot, ms, "answered");
  }
  function skip() {
    if (!S.current || S.current.retries < 1) return;
    event("skip");
    record(-1, 0, "images_failed");
  }

  /* The end: send the answers (if the kit has an endpoint), else or on failure offer
     the CSV file and a copy; then the completion link. */
  function csvField(v) {
    v = String(v);
    return /[",\n\r]/.test(v) ? '"' + v.replace(/"/g, '""') + '"' : v;
  }
  function csv() {
    return [HEADER].concat(S.rows).map(function (r) { return r.map(csvField).join(","); }).join("\r\n") + "\r\n";
  }
  function payload() {
    return JSON.stringify({
      format: "vaserender-survey-responses", version: 1, kit_id: C.kit_id, participant: S.participant,
      session_seed: S.seed, url_parameters: S.url, started: S.started, finished: S.finished,
      columns: HEADER, rows: S.rows, csv: csv(), log: S.log, user_agent: navigator.userAgent
    });
  }
  function finish() {
    $("progress-bar").style.width = "100%";
    if (!S.finished) S.finished = new Date().toISOString();
    show("done");
    save();
    $("thanks-body").innerHTML = T("text-thanks");
    if (C.redirect) { $("finish").href = C.redirect; }
    if (C.results_url && !S.sent) send();
    else if (S.sent) sent();
    else offerSave("text-save-prompt");
  }
  function status(id) { $("status").textContent = plain(id); $("status").dataset.state = id.replace("text-", ""); }
  function offerSave(id) {
    status(id);
    $("save").hidden = false;
    $("send-again").hidden = !C.results_url;
    $("finish").hidden = !C.redirect;
  }
  function send() {
    status("text-sending");
    $("save").hidden = true;
    fetch(C.results_url, { method: "POST", headers: { "Content-Type": "application/json" }, body: payload() })
      .then(function (r) {
        if (!r.ok) throw new Error("HTTP " + r.status);
        S.sent = true; event("sent"); save(); sent();
      })
      .catch(function (err) { event("send_failed", { error: String(err) }); save(); offerSave("text-send-failed"); });
  }
  function sent() {
    status("text-sent");
    $("save").hidden = true;
    if (C.redirect) { window.location.assign(C.redirect); }
  }
  function download() {
    var blob = new Blob([csv()], { type: "text/csv" });
    var a = document.createElement("a");
    a.href = URL.createObjectURL(blob);
    a.download = "vase-survey-" + C.kit_id + "-" + S.participant.replace(/[^A-Za-z0-9_-]/g, "_") + ".csv";
    document.body.appendChild(a); a.click(); a.remove();
    S.saved = true; event("downloaded"); save();
  }
  function copied() { $("copy-status").textContent = plain("text-copied"); S.saved = true; event("copied"); save(); }
  function copyManually() {
    var box = $("copy-text");
    box.hidden = false; box.value = csv(); box.focus(); box.select();
    var ok = false;
    try { ok = document.execCommand("copy"); } catch (e) { ok = false; }
    if (ok) copied(); else $("copy-status").textContent = plain("text-copy-manual");
  }
  function copy() {
    if (navigator.clipboard && navigator.clipboard.writeText) {
      navigator.clipboard.writeText(csv()).then(copied, copyManually);
    } else {
      copyManually();
    }
  }

  /* Static texts, then the page the session is on. */
  document.title = $("title").textContent = plain("text-title");
  Array.prototype.forEach.call(document.querySelectorAll("[data-text]"), function (el) {
    el.innerHTML = T(el.dataset.text);
  });
  $("consent-body").innerHTML = T("text-consent");
  $("background-body").innerHTML = T("text-background");
  $("instructions-body").innerHTML = T("text-instructions");
  $("participant").value = S.participant || url.participant || ("P" + S.seed.toString(36));
  $("participant").readOnly = !!url.participant;
  $("agree").addEventListener("click", function () {
    S.participant = $("participant").value.trim() || ("P" + S.seed.toString(36));
    show("background");
    save();
  });
  Array.prototype.forEach.call(document.querySelectorAll("input[name=education]"), function (r) {
    r.addEventListener("change", function () { $("background-next").disabled = false; });
  });
  $("background-next").addEventListener("click", function () {
    var r = document.querySelector("input[name=education]:checked");
    S.education = r ? r.value : "";
    show("instructions");
    save();
  });
  $("start").addEventListener("click", function () { show("trial"); nextTrial(); });
  $("retry").addEventListener("click", retry);
  $("skip").addEventListener("click", skip);
  $("download").addEventListener("click", download);
  $("copy").addEventListener("click", copy);
  $("send-again").addEventListener("click", send);
  document.addEventListener("keydown", function (e) {
    // one answer per key press: no key repeat, no shortcuts (Ctrl+C is not "C")
    if (S.page !== "trial" || e.repeat || e.ctrlKey || e.metaKey || e.altKey || e.shiftKey) return;
    var k = (e.key || "").toUpperCase(), slot = POS.indexOf(k);
    if (slot < 0 && "1234".indexOf(k) >= 0 && k.length === 1) slot = parseInt(k, 10) - 1;
    if (slot >= 0) choose(slot);
  });
  // Hover highlights only after the pointer has really moved on this screen.
  $("choices").addEventListener("pointermove", function (e) {
    var p = screen.pointer;
    if (!p || Math.abs(e.clientX - p[0]) + Math.abs(e.clientY - p[1]) > 4) $("choices").classList.add("live");
  });
  document.addEventListener("pointerdown", function (e) { screen.pointer = [e.clientX, e.clientY]; }, true);
  window.addEventListener("beforeunload", function (e) {
    var unsaved = S.page === "done" && !S.sent && !S.saved;
    if (S.page === "consent" || (S.page === "done" && !unsaved)) return;
    e.preventDefault();
    e.returnValue = "";
  });

  show(S.page);
  if (S.page === "trial") { if (S.current) render(); else nextTrial(); }
  else if (S.page === "done") finish();
})();
