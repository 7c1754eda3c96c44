"""The web kit in a real headless browser: a scripted participant completes the survey,
the CSV it downloads parses back through `vaserender survey ingest`, and the page shows
the screens the Python session (`kit_web.web_session`) draws from the same seed and answers."""

import csv
import json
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


@pytest.mark.parametrize("design", ["adaptive", "balanced"])
def test_web_survey_end_to_end(tmp_path, browser, dataset, design):
    ds = dataset
    runner = CliRunner()
    res = runner.invoke(main, ["survey", "kit", str(ds), "-o", str(tmp_path / "kit"), "--web", "--trials", "8",
                               "--attention", "2", "--web-design", design, "--seed", "4"])
    assert res.exit_code == 0, res.output
    kit = json.loads((tmp_path / "kit" / "kit.json").read_text())
    score = {it["image_id"]: it["style_score"] for it in kit["items"]}
    url = (tmp_path / "kit" / "web" / "index.html").resolve().as_uri() + "?participant=T1&seed=99"
    def best_style(number, ids, check):
        return check or "ABCD"[max(range(4), key=lambda k: score[ids[k]])]

    screens, _, path = run_page(browser, url, best_style, screens=10, csv_path=tmp_path / "answers.csv")
    expected = [(ids, pos) for ids, _, pos in screens]
    rows = list(csv.DictReader(open(path, newline="")))
    assert len(rows) == 10
    for row, (ids, pos) in zip(rows, expected):
        assert [row[f"item_{p}"] for p in "ABCD"] == ids
        assert row["chosen_position"] == pos and row["chosen_id"] == ids["ABCD".index(pos)]
        assert row["participant"] == "T1" and row["design_education"] == "yes" and row["kit_id"] == kit["kit_id"]
        assert float(row["response_ms"]) >= 0
    checks = [r for r in rows if r["attention_check"]]
    assert len(checks) == 2 and all(r["attention_passed"] == "true" for r in checks)
    scored = [r for r in rows if not r["attention_check"]]
    assert all(len({r[f"item_{p}"] for p in "ABCD"}) == 4 for r in scored)
    if design == "balanced":
        planned = sorted(sorted(t["items"]) for t in kit["trials"] if not t["attention"])
        assert sorted(sorted(r[f"item_{p}"] for p in "ABCD") for r in scored) == planned
    res = runner.invoke(main, ["survey", "ingest", str(path), "--kit", str(tmp_path / "kit"), "-o", str(tmp_path / "res")])
    assert res.exit_code == 0, res.output
    out = json.loads((tmp_path / "res" / "results.json").read_text())
    assert out["counts"]["scored_trials"] == 8 and out["counts"]["attention_failed"] == 0


def run_page(browser, url, answer, *, screens, csv_path):
    """Complete the survey at ``url``; ``answer(number, ids, check)`` gives a position A-D.

    Returns the screens as (ids in screen order, instructed position or "", answer),
    the config the page ran with, and the downloaded CSV's path.
    """
    page = browser.new_page(accept_downloads=True)
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url)
    assert "take part" in page.inner_text("#consent")
    config = page.evaluate("window.VASE_SURVEY")
    page.click("#agree")
    page.check("input[name=education][value=yes]")
    page.click("#background-next")
    page.click("#start")
    shown = []
    for number in range(1, screens + 1):
        page.wait_for_selector(f"#choices[data-ready='{number}']")
        assert page.inner_text("#progress-text") == f"Screen {number} of {screens}"
        prompt = page.inner_text("#prompt")
        ids = [b.get_attribute("data-id") for b in page.query_selector_all(".choice")]
        check = prompt.rstrip(".").split()[-1] if "Attention check" in prompt else ""
        pos = answer(number, ids, check)
        shown.append((ids, check, pos))
        page.click(f".choice[data-position='{pos}']")
    page.wait_for_selector("#download", state="visible")
    with page.expect_download() as info:
        page.click("#download")
    info.value.save_as(csv_path)
    page.close()
    assert not errors, errors
    return shown, config, csv_path


# A fixed answer for each screen number; attention checks get the instructed position.
SCRIPT = "ACDBBADCCBDAADBCDDCA"


def scripted(number, check):
    return check or SCRIPT[(number - 1) % len(SCRIPT)]


@pytest.mark.parametrize("design", ["adaptive", "balanced"])
def test_web_session_matches_the_python_protocol(tmp_path, browser, dataset, design):
    res = CliRunner().invoke(main, ["survey", "kit", str(dataset), "-o", str(tmp_path / "kit"), "--web", "--trials", "24",
                                    "--attention", "3", "--web-design", design, "--seed", "2"])
    assert res.exit_code == 0, res.output
    url = (tmp_path / "kit" / "web" / "index.html").resolve().as_uri() + "?participant=T2&seed=3141592653"
    page, config, path = run_page(browser, url, lambda number, ids, check: scripted(number, check),
                                  screens=27, csv_path=tmp_path / "answers.csv")

    def choose(screen):
        return POSITIONS.index(scripted(screen.number, screen.check))

    python = web_session(config, seed=3141592653, choose=choose)
    ids = [it["id"] for it in config["items"]]
    assert [s.number for s in python] == list(range(1, 28))
    for (page_ids, page_check, page_pos), screen in zip(page, python, strict=True):
        assert page_ids == [ids[i] for i in screen.items], screen.number
        assert page_check == screen.check and page_pos == POSITIONS[screen.chosen], screen.number
    rows = list(csv.DictReader(open(path, newline="")))
    assert [[r[f"item_{p}"] for p in "ABCD"] for r in rows] == [[ids[i] for i in s.items] for s in python]
    assert all(r["session_seed"] == "3141592653" for r in rows)
    assert sum(bool(s.check) for s in python) == 3
    if design == "adaptive":
        # The answers steer the adaptive trials: other answers, other screens.
        other = web_session(config, seed=3141592653, choose=lambda s: (choose(s) + (0 if s.check else 1)) % 4)
        assert [s.items for s in other] != [s.items for s in python]
