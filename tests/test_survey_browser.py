"""The web kit in a real headless browser (Chromium through Playwright).

A scripted participant completes the survey; the CSV it saves, and the JSON it POSTs
to a results endpoint on 127.0.0.1, parse back through `vaserender survey ingest`;
the page shows the screens the Python session (`kit_web.web_session`) draws from the
same seed and answers, across reloads. Each convention of online studies is checked
on its own: reload resume and the leave-page warning, key repeat and modifier keys,
the minimum response time, pictures that fail to load, hover carry-over, platform
URL parameters, the completion redirect, the copy fallback and a phone viewport.
"""

import csv
import json
import shutil
import threading
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest
from click.testing import CliRunner

from survey_helpers import build_dataset
from vaserender.cli import main
from vaserender.survey import POSITIONS
from vaserender.survey.kit_web import web_session

CHROMIUM = Path("/usr/bin/chromium")
pytestmark = pytest.mark.skipif(not CHROMIUM.exists(), reason="needs Debian's chromium at /usr/bin/chromium (apt-get install chromium)")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run"]
PHONE = {"viewport": {"width": 390, "height": 844}, "device_scale_factor": 2, "is_mobile": True, "has_touch": True}


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip("playwright.sync_api", reason="needs the playwright package")
    with sync_api.sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=ARGS)
        yield b
        b.close()


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return build_dataset(tmp_path_factory.mktemp("browser"), count=6)


class Host:
    """A static host for a kit's web/ folder on 127.0.0.1 with a results endpoint (POST /results)
    and a completion page (/complete); ``status`` is what the endpoint answers."""

    def __init__(self):
        self.folder, self.posts, self.status = None, [], 200
        host = self

        class Handler(SimpleHTTPRequestHandler):
            def __init__(self, *args, **kwargs):
                super().__init__(*args, directory=str(host.folder), **kwargs)

            def do_GET(self):
                if self.path.startswith("/complete"):
                    self.send_response(200)
                    self.end_headers()
                    self.wfile.write(b"<p id='complete'>study complete</p>")
                    return
                super().do_GET()

            def do_POST(self):
                body = self.rfile.read(int(self.headers["Content-Length"]))
                host.posts.append({"path": self.path, "type": self.headers["Content-Type"], "body": body})
                self.send_response(host.status)
                self.end_headers()

            def log_message(self, *args):
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}"
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()

    def close(self):
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture
def host():
    h = Host()
    yield h
    h.close()


def make_kit(tmp_path, dataset, *options, name="kit"):
    res = CliRunner().invoke(main, ["survey", "kit", str(dataset), "-o", str(tmp_path / name), "--web", "--recovery", "0",
                                    *[str(o) for o in options]])
    assert res.exit_code == 0, res.output
    return tmp_path / name, json.loads((tmp_path / name / "kit.json").read_text())


def file_url(kit_dir, query=""):
    return (kit_dir / "web" / "index.html").resolve().as_uri() + query


def stored(page):
    """The session the page keeps in localStorage."""
    return page.evaluate("(() => { const k = Object.keys(localStorage).find(k => k.startsWith('vaserender-survey:'));"
                         " return k ? JSON.parse(localStorage.getItem(k)) : null; })()")


def begin(page, url, *, tap=False):
    page.goto(url)
    assert "take part" in page.inner_text("#consent")
    act = page.tap if tap else page.click
    act("#agree")
    act("input[name=education][value=yes]")
    act("#background-next")
    act("#start")


def answer_screens(page, answer, *, first, last, tap=False):
    """Answer screens ``first..last``; ``answer(number, ids, check)`` gives a position A-D.
    Returns (ids in screen order, instructed position or "", answer) per screen."""
    shown = []
    for number in range(first, last + 1):
        page.wait_for_selector(f"#choices[data-armed='{number}']")
        ids = [b.get_attribute("data-id") for b in page.query_selector_all(".choice")]
        check = page.get_attribute("#choices", "data-check")
        pos = answer(number, ids, check)
        shown.append((ids, check, pos))
        (page.tap if tap else page.click)(f".choice[data-position='{pos}']")
    return shown


def save_csv(page, path):
    page.wait_for_selector("#download", state="visible")
    with page.expect_download() as info:
        page.click("#download")
    info.value.save_as(path)
    return list(csv.DictReader(open(path, newline="")))


def ingest(tmp_path, kit_dir, *files):
    res = CliRunner().invoke(main, ["survey", "ingest", *map(str, files), "--kit", str(kit_dir), "-o", str(tmp_path / "res")])
    assert res.exit_code == 0, res.output
    return res, json.loads((tmp_path / "res" / "results.json").read_text())


@pytest.mark.parametrize("design", ["adaptive", "balanced"])
def test_web_survey_end_to_end(tmp_path, browser, dataset, design):
    kit_dir, kit = make_kit(tmp_path, dataset, "--trials", 8, "--attention", 2, "--web-design", design, "--seed", 4)
    assert kit["parameters"]["min_rt_ms"] == 300
    score = {it["image_id"]: it["style_score"] for it in kit["items"]}
    page = browser.new_page(accept_downloads=True)
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    begin(page, file_url(kit_dir, "?participant=T1&seed=99&study=lab-1"))
    assert page.inner_text("#progress-text") == "Screen 1 of 10"

    def best_style(number, ids, check):
        return check or "ABCD"[max(range(4), key=lambda k: score[ids[k]])]

    shown = answer_screens(page, best_style, first=1, last=10)
    rows = save_csv(page, tmp_path / "answers.csv")
    assert not errors, errors
    assert len(rows) == 10
    for row, (ids, _, pos) in zip(rows, shown):
        assert [row[f"item_{p}"] for p in "ABCD"] == ids
        assert row["chosen_position"] == pos and row["chosen_id"] == ids["ABCD".index(pos)]
        assert row["participant"] == "T1" and row["design_education"] == "yes" and row["kit_id"] == kit["kit_id"]
        assert row["study"] == "lab-1" and row["status"] == "answered" and row["image_errors"] == "0"
        assert float(row["response_ms"]) >= 300  # the minimum response time
    checks = [r for r in rows if r["attention_check"]]
    assert len(checks) == 2 and all(r["attention_passed"] == "true" for r in checks)
    scored = [r for r in rows if not r["attention_check"]]
    assert all(len({r[f"item_{p}"] for p in "ABCD"}) == 4 for r in scored)
    if design == "balanced":
        planned = sorted(sorted(t["items"]) for t in kit["trials"] if not t["attention"])
        assert sorted(sorted(r[f"item_{p}"] for p in "ABCD") for r in scored) == planned
    _, out = ingest(tmp_path, kit_dir, tmp_path / "answers.csv")
    assert out["counts"]["scored_trials"] == 8 and out["counts"]["attention_failed"] == 0
    choices = [json.loads(line) for line in open(tmp_path / "res" / "choices.jsonl")]
    assert {c["study"] for c in choices} == {"lab-1"}


# A fixed answer for each screen number; attention checks get the instructed position.
SCRIPT = "ACDBBADCCBDAADBCDDCA"


def scripted(number, check):
    return check or SCRIPT[(number - 1) % len(SCRIPT)]


@pytest.mark.parametrize("design, views", [("adaptive", "any"), ("balanced", "any"), ("adaptive", "one")])
def test_web_session_matches_the_python_protocol_across_reloads(tmp_path, browser, dataset, design, views):
    kit_dir, kit = make_kit(tmp_path, dataset, "--trials", 24, "--attention", 3, "--web-design", design, "--seed", 2,
                            "--views-per-screen", views, "--min-rt-ms", 0)
    page = browser.new_page(accept_downloads=True)
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    begin(page, file_url(kit_dir, "?participant=T2&seed=3141592653"))
    config = page.evaluate("window.VASE_SURVEY")
    answer = lambda number, ids, check: scripted(number, check)  # noqa: E731
    shown = answer_screens(page, answer, first=1, last=9)
    page.reload()  # a reload mid-session resumes it: same code, seed, screen and answers
    shown += answer_screens(page, answer, first=10, last=19)
    page.wait_for_selector("#choices[data-armed='20']")
    before = [b.get_attribute("data-id") for b in page.query_selector_all(".choice")]
    page.reload()
    page.wait_for_selector("#choices[data-armed='20']")
    assert [b.get_attribute("data-id") for b in page.query_selector_all(".choice")] == before  # not drawn again
    shown += answer_screens(page, answer, first=20, last=27)
    rows = save_csv(page, tmp_path / "answers.csv")
    assert not errors, errors

    def choose(screen):
        return POSITIONS.index(scripted(screen.number, screen.check))

    python = web_session(config, seed=3141592653, choose=choose)
    ids = [it["id"] for it in config["items"]]
    assert [s.number for s in python] == list(range(1, 28))
    for (page_ids, page_check, page_pos), screen in zip(shown, python, strict=True):
        assert page_ids == [ids[i] for i in screen.items], screen.number
        assert page_check == screen.check and page_pos == POSITIONS[screen.chosen], screen.number
    assert [[r[f"item_{p}"] for p in "ABCD"] for r in rows] == [[ids[i] for i in s.items] for s in python]
    assert all(r["session_seed"] == "3141592653" and r["participant"] == "T2" for r in rows)
    assert sum(bool(s.check) for s in python) == 3
    vase = {it["image_id"]: it["vase_id"] for it in kit["items"]}
    shared = sum(len({vase[r[f"item_{p}"]] for p in "ABCD"}) < 4 for r in rows)
    if views == "one":
        assert shared == 0  # never both views of one vase on a screen
    if design == "adaptive" and views == "any":
        assert config["groups"] is None
        # The answers steer the adaptive trials: other answers, other screens.
        other = web_session(config, seed=3141592653, choose=lambda s: (choose(s) + (0 if s.check else 1)) % 4)
        assert [s.items for s in other] != [s.items for s in python]


def test_reload_resumes_and_leaving_asks_first(tmp_path, browser, dataset):
    kit_dir, _ = make_kit(tmp_path, dataset, "--trials", 6, "--attention", 0, "--min-rt-ms", 0)
    page = browser.new_page()
    begin(page, file_url(kit_dir))  # no participant code in the URL: the page makes one
    code, seed = stored(page)["participant"], stored(page)["seed"]
    answer_screens(page, lambda n, ids, check: "B", first=1, last=4)
    page.reload()
    page.wait_for_selector("#choices[data-armed='5']")
    state = stored(page)
    assert page.inner_text("#progress-text") == "Screen 5 of 6"
    assert (state["participant"], state["seed"], len(state["rows"])) == (code, seed, 4)
    assert [r[10] for r in state["rows"]] == ["B"] * 4
    assert any(e["event"] == "resumed" for e in state["log"])
    # Leaving mid-session asks for confirmation (the browser's own beforeunload dialog).
    dialogs = []
    page.on("dialog", lambda d: (dialogs.append(d.type), d.dismiss()))  # dismiss: stay on the page
    page.click(".choice[data-position='A']")  # the page may only ask after a user gesture
    page.wait_for_selector("#choices[data-armed='6']")
    with pytest.raises(Exception):  # the navigation is cancelled
        page.goto("about:blank", timeout=5000)
    assert dialogs == ["beforeunload"] and page.url.startswith("file:")
    assert len(stored(page)["rows"]) == 5
    page.close()


def test_key_repeat_modifiers_and_the_minimum_response_time(tmp_path, browser, dataset):
    kit_dir, _ = make_kit(tmp_path, dataset, "--trials", 6, "--attention", 0, "--min-rt-ms", 0)
    page = browser.new_page()
    begin(page, file_url(kit_dir))
    page.wait_for_selector("#choices[data-armed='1']")
    page.keyboard.down("a")  # answers screen 1
    page.wait_for_selector("#choices[data-armed='2']")
    for _ in range(8):  # holding the key: repeated keydown events (repeat = true)
        page.keyboard.down("a")
    page.keyboard.up("a")
    for combo in ("Control+c", "Shift+B", "Alt+d", "Meta+a"):
        page.keyboard.press(combo)
    assert len(stored(page)["rows"]) == 1 and page.inner_text("#progress-text") == "Screen 2 of 6"
    page.keyboard.press("c")
    page.wait_for_selector("#choices[data-armed='3']")
    assert [r[10] for r in stored(page)["rows"]] == ["A", "C"]
    page.close()

    slow_dir, _ = make_kit(tmp_path, dataset, "--trials", 6, "--attention", 0, "--min-rt-ms", 60000, name="slow")
    page = browser.new_page()
    begin(page, file_url(slow_dir))
    page.wait_for_selector("#choices[data-ready='1']")
    page.keyboard.press("a")
    page.click(".choice[data-position='B']")
    assert stored(page)["rows"] == [] and page.get_attribute("#choices", "data-armed") is None
    assert page.inner_text("#progress-text") == "Screen 1 of 6"
    page.close()


def test_a_screen_whose_pictures_failed_accepts_no_answer(tmp_path, browser, dataset):
    kit_dir, kit = make_kit(tmp_path, dataset, "--trials", 3, "--attention", 0, "--min-rt-ms", 0)
    images = kit_dir / "web" / "images"
    shutil.move(images, tmp_path / "away")
    page = browser.new_page(accept_downloads=True)
    begin(page, file_url(kit_dir, "?participant=F1"))
    page.wait_for_selector("#choices[data-failed='1']")
    assert page.is_visible("#image-error") and not page.is_visible("#skip")  # a retry first
    page.keyboard.press("a")
    page.click(".choice[data-position='B']", force=True)
    assert stored(page)["rows"] == []
    shutil.move(tmp_path / "away", images)  # the connection is back
    page.click("#retry")
    page.wait_for_selector("#choices[data-armed='1']")
    shutil.move(images, tmp_path / "away")  # lost again: screen 2's new pictures fail (screen 1's are cached)
    answer_screens(page, lambda n, ids, check: "D", first=1, last=1)
    page.wait_for_selector("#choices[data-failed='2']")
    page.click("#retry")
    page.wait_for_selector("#skip", state="visible")
    shutil.move(tmp_path / "away", images)
    page.click("#skip")
    answer_screens(page, lambda n, ids, check: "A", first=3, last=3)
    rows = save_csv(page, tmp_path / "answers.csv")
    assert [(r["trial"], r["status"], r["chosen_position"]) for r in rows] == [
        ("1", "answered", "D"), ("2", "images_failed", ""), ("3", "answered", "A")]
    log = stored(page)["log"]
    failures = [sum(e["event"] == "image_error" and e["screen"] == n for e in log) for n in (1, 2, 3)]
    assert failures[0] == 4 and failures[1] > 0 and failures[2] == 0
    assert [int(r["image_errors"]) for r in rows] == failures  # each answer carries its screen's failed loads
    assert [e["event"] for e in log].count("retry") == 2 and [e["event"] for e in log].count("skip") == 1
    res, out = ingest(tmp_path, kit_dir, tmp_path / "answers.csv")
    assert out["counts"]["scored_trials"] == 2 and "pictures did not load" in res.output


def test_no_hover_carry_over_between_screens(tmp_path, browser, dataset):
    kit_dir, _ = make_kit(tmp_path, dataset, "--trials", 4, "--attention", 0, "--min-rt-ms", 0)
    page = browser.new_page()
    begin(page, file_url(kit_dir))
    page.wait_for_selector("#choices[data-armed='1']")
    border = "getComputedStyle(document.querySelector(\".choice[data-position='B']\")).borderTopColor"
    rest = page.evaluate(border)
    box = page.query_selector(".choice[data-position='B']").bounding_box()
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(x - 10, y)
    page.mouse.move(x, y)
    assert page.evaluate(border) != rest  # the highlight works once the pointer moves
    page.mouse.down()
    page.mouse.up()
    page.wait_for_selector("#choices[data-armed='2']")
    assert page.evaluate(border) == rest  # the next screen: the tile under the still pointer is not highlighted
    page.mouse.move(x + 1, y + 1)
    assert page.evaluate(border) == rest  # nor after a jitter of a pixel
    page.mouse.move(x + 12, y + 6)
    assert page.evaluate(border) != rest
    assert len(stored(page)["rows"]) == 1


def test_results_endpoint_platform_parameters_and_redirect(tmp_path, browser, dataset, host):
    kit_dir, kit = make_kit(tmp_path, dataset, "--trials", 5, "--attention", 1, "--min-rt-ms", 0,
                            "--results-url", f"{host.url}/results", "--redirect", f"{host.url}/complete?cc=C0DE")
    host.folder = kit_dir / "web"
    page = browser.new_page()
    begin(page, f"{host.url}/index.html?PROLIFIC_PID=5f1a&STUDY_ID=st9&SESSION_ID=se3")
    assert page.input_value("#participant") == "5f1a"
    answer_screens(page, lambda n, ids, check: check or "C", first=1, last=6)
    page.wait_for_url(f"{host.url}/complete?cc=C0DE")
    assert page.inner_text("#complete") == "study complete"
    assert len(host.posts) == 1 and host.posts[0]["path"] == "/results" and host.posts[0]["type"] == "application/json"
    doc = json.loads(host.posts[0]["body"])
    assert doc["format"] == "vaserender-survey-responses" and doc["kit_id"] == kit["kit_id"]
    assert doc["participant"] == "5f1a"
    assert doc["url_parameters"] == {"participant": "5f1a", "study": "st9", "session": "se3", "prolific_pid": "5f1a"}
    assert len(doc["rows"]) == 6 and doc["columns"][0] == "participant"
    (tmp_path / "posted.json").write_bytes(host.posts[0]["body"])
    _, out = ingest(tmp_path, kit_dir, tmp_path / "posted.json")  # what the endpoint stored ingests as it is
    assert out["counts"]["scored_trials"] == 5 and out["counts"]["participants"] == 1
    choices = [json.loads(line) for line in open(tmp_path / "res" / "choices.jsonl")]
    assert {(c["participant"], c["study"], c["session"]) for c in choices} == {("5f1a", "st9", "se3")}


def test_phone_viewport_with_a_failing_endpoint_and_the_copy_fallback(tmp_path, browser, dataset, host):
    kit_dir, kit = make_kit(tmp_path, dataset, "--trials", 4, "--attention", 0, "--min-rt-ms", 0,
                            "--results-url", f"{host.url}/results", "--redirect", f"{host.url}/complete?cc=C0DE")
    host.folder, host.status = kit_dir / "web", 500
    context = browser.new_context(**PHONE)
    context.grant_permissions(["clipboard-read", "clipboard-write"], origin=host.url)
    page = context.new_page()
    begin(page, f"{host.url}/index.html?participant=M1", tap=True)
    page.wait_for_selector("#choices[data-armed='1']")
    tiles = [b.bounding_box() for b in page.query_selector_all(".choice")]
    assert len({round(t["x"]) for t in tiles}) == 2 and len({round(t["y"]) for t in tiles}) == 2  # 2 x 2
    assert max(t["x"] + t["width"] for t in tiles) <= 390 and max(t["y"] + t["height"] for t in tiles) <= 844
    assert page.evaluate("document.documentElement.scrollWidth") <= 390  # no sideways scrolling
    answer_screens(page, lambda n, ids, check: "B", first=1, last=4, tap=True)
    page.wait_for_selector("#status[data-state='send-failed']")
    assert len(host.posts) == 1 and page.url.startswith(host.url + "/index.html")  # no redirect before the answers are safe
    assert page.is_visible("#download") and page.is_visible("#copy") and page.is_visible("#finish")
    page.tap("#copy")
    page.wait_for_function("document.getElementById('copy-status').textContent.length > 0")
    copied = page.evaluate("navigator.clipboard.readText()")
    rows = list(csv.DictReader(copied.splitlines()))
    assert [r["chosen_position"] for r in rows] == ["B"] * 4 and rows[0]["participant"] == "M1"
    host.status = 200
    page.tap("#send-again")
    page.wait_for_url(f"{host.url}/complete?cc=C0DE")
    assert len(host.posts) == 2 and json.loads(host.posts[1]["body"])["csv"] == copied
    context.close()
