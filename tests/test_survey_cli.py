"""The survey commands end to end: kit -> answers -> ingest -> weights fit -> evolve."""

import csv
import json

import numpy as np
import pytest

from survey_helpers import WEB_HEADER, build_dataset, run, web_rows, write_csv
from vaserender.io import load_weights


@pytest.fixture(scope="module")
def kit(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("survey")
    ds = build_dataset(tmp)
    run("survey", "kit", ds, "-o", tmp / "kit", "--seed", 3, "--trials", 30)
    record = json.loads((tmp / "kit" / "kit.json").read_text())
    return tmp, record


def test_kit_folder(kit):
    tmp, record = kit
    k = tmp / "kit"
    assert (k / "print" / "survey.pdf").read_bytes()[:5] == b"%PDF-"
    assert (k / "web" / "index.html").is_file() and (k / "web" / "config.js").is_file()
    assert len(list((k / "web" / "images").glob("*.png"))) == len(record["items"]) == 24
    assert record["seed"] == 3 and record["parameters"]["trials"] == 30 and "numpy" in record["software"]
    rows = list(csv.DictReader(open(k / "key.csv")))
    assert len(rows) == 4 * len(record["trials"]) == 4 * 32
    scored = [t for t in record["trials"] if not t["attention"]]
    counts = np.unique([i for t in scored for i in t["items"]], return_counts=True)[1]
    assert counts.max() - counts.min() <= 1
    assert sum(1 for t in record["trials"] if t["attention"]) == 2
    texts = (k / "web" / "index.html").read_text()
    assert 'id="text-consent"' in texts and 'id="text-instructions"' in texts


def test_kit_is_reproducible_and_keeps_old_output_on_error(kit, tmp_path):
    tmp, record = kit
    run("survey", "kit", tmp / "ds", "-o", tmp_path / "k2", "--seed", 3, "--trials", 30, "--print")
    again = json.loads((tmp_path / "k2" / "kit.json").read_text())
    assert again["trials"] == record["trials"] and again["kit_id"] == record["kit_id"]
    bad = run("survey", "kit", tmp / "ds", "-o", tmp_path / "k2", "--texts", tmp_path / "nope.html", ok=False)
    assert bad.exit_code == 1 and "nope.html" in bad.output
    assert (tmp_path / "k2" / "kit.json").is_file()


def _answers(tmp, record, rng, *, n=6, fail_one=False):
    truth = {it["image_id"]: 1.5 * it["standardised"]["smoothness"] + 1.0 * it["standardised"]["end_angles"]
             for it in record["items"]}
    files = []
    for p in range(n):
        rows = web_rows(record, participant=f"P{p}", utility=truth, rng=rng, fail_checks=fail_one and p == 0)
        files.append(write_csv(tmp / f"web_P{p}.csv", WEB_HEADER, rows))
    return files, truth


def test_ingest_fit_and_evolve(kit, tmp_path):
    tmp, record = kit
    rng = np.random.default_rng(21)
    files, truth = _answers(tmp_path, record, rng, fail_one=True)
    kid = record["kit_id"]
    paper = write_csv(tmp_path / "paper.csv", ["kit_id", "participant", "trial", "choice"],
                      [[kid, "S1", t["trial"], t["attention"] or "ABCD"[t["trial"] % 4]] for t in record["trials"][:10]]
                      + [[kid, "S1", 11, ""]])
    res = run("survey", "ingest", *files, paper, "--kit", tmp / "kit", "-o", tmp_path / "results")
    assert "failed the attention check" in res.output and "'P0'" in res.output and "unanswered" in res.output
    out = json.loads((tmp_path / "results" / "results.json").read_text())
    assert out["counts"]["participants_excluded"] == ["P0"] and out["counts"]["participants"] == 7
    paper_scored = sum(1 for t in record["trials"][:10] if not t["attention"])
    assert out["counts"]["scored_trials"] == 5 * 30 + paper_scored  # P0 excluded; paper: checks not scored
    items = [json.loads(line) for line in open(tmp_path / "results" / "items.jsonl")]
    assert sum(i["wins"] for i in items) == out["counts"]["scored_trials"]
    assert sum(i["shown"] for i in items) == 4 * out["counts"]["scored_trials"]
    for i in items:
        assert i["score"] == pytest.approx(i["points"] / (i["shown"] + 1))
    s = np.array([i["strength"] for i in items])
    t = np.array([truth[i["image_id"]] for i in items])
    assert np.corrcoef(s, t)[0, 1] > 0.6
    assert (tmp_path / "results" / "strengths.png").stat().st_size > 1000

    for method in ("logit", "spearman"):
        w = tmp_path / f"w_{method}.json"
        run("weights", "fit", tmp_path / "results", "--method", method, "-o", w, "--plot", tmp_path / f"{method}.png")
        doc = json.loads(w.read_text())
        weights = load_weights(str(w))
        assert set(weights.values) == set(doc["weights"]) and doc["parameters"]["method"] == method
        assert "software" in doc and (tmp_path / f"{method}.png").is_file()
    doc = json.loads((tmp_path / "w_logit.json").read_text())
    assert doc["weights"]["smoothness"] > 0 and doc["standard_errors"]["smoothness"] > 0
    run("evolve", "--weights", tmp_path / "w_logit.json", "--generations", 2, "--seed", 1, "-o", tmp_path / "ev.jsonl")
    assert (tmp_path / "ev.jsonl").is_file()


@pytest.mark.parametrize("change, message", [
    (lambda r: r.__setitem__(6, "deadbeef0000_upright"), "unknown image id 'deadbeef0000_upright'"),
    (lambda r: r.__setitem__(11, r[7]), "is not the item at position"),
    (lambda r: r.__setitem__(10, "E"), "field 'chosen_position' must be one of A, B, C, D"),
    (lambda r: r.__setitem__(12, "fast"), "field 'response_ms' must be a number"),
    (lambda r: r.__setitem__(0, ""), "field 'participant' is empty"),
    (lambda r: r.__setitem__(1, "otherkit0000"), "answers of another kit"),
])
def test_ingest_rejects_bad_rows(kit, tmp_path, change, message):
    tmp, record = kit
    rows = web_rows(record, participant="P", utility={i["image_id"]: 0 for i in record["items"]}, rng=np.random.default_rng(1))
    change(rows[4])
    f = write_csv(tmp_path / "bad.csv", WEB_HEADER, rows)
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "keep.txt").write_text("old")
    res = run("survey", "ingest", f, "--kit", tmp / "kit", "-o", tmp_path / "results", ok=False)
    assert res.exit_code == 1
    assert message in res.output and "bad.csv, line 6" in res.output, res.output
    assert (tmp_path / "results" / "keep.txt").read_text() == "old"  # previous output kept


def test_ingest_rejects_duplicates_and_missing_columns(kit, tmp_path):
    tmp, record = kit
    rows = web_rows(record, participant="P", utility={i["image_id"]: 0 for i in record["items"]}, rng=np.random.default_rng(2))
    a = write_csv(tmp_path / "a.csv", WEB_HEADER, rows)
    b = write_csv(tmp_path / "b.csv", WEB_HEADER, rows[:3])
    res = run("survey", "ingest", a, b, "--kit", tmp / "kit", "-o", tmp_path / "r", ok=False)
    assert "participant 'P' trial 1 repeats" in res.output and "a.csv, line 2" in res.output
    c = write_csv(tmp_path / "c.csv", WEB_HEADER[:8], [r[:8] for r in rows])
    res = run("survey", "ingest", c, "--kit", tmp / "kit", "-o", tmp_path / "r", ok=False)
    assert "c.csv, line 1: missing columns" in res.output and "chosen_position" in res.output
    p = write_csv(tmp_path / "p.csv", ["kit_id", "participant", "trial", "choice"],
                  [[record["kit_id"], "S", 99, "A"], [record["kit_id"], "S", 2, "Q"]])
    res = run("survey", "ingest", p, "--kit", tmp / "kit", "-o", tmp_path / "r", ok=False)
    assert "p.csv, line 2: field 'trial' = 99 is not in the kit's key" in res.output
    assert "p.csv, line 3: field 'choice' must be one of A, B, C, D" in res.output
    assert not (tmp_path / "r").exists()


def test_invalid_rows_carry_file_line_and_field(kit, tmp_path):
    from vaserender.errors import InvalidRows
    from vaserender.survey.ingest import read_responses

    tmp, record = kit
    rows = web_rows(record, participant="P", utility={i["image_id"]: 0 for i in record["items"]}, rng=np.random.default_rng(3))
    rows[1][12] = "slow"  # line 3: response_ms
    rows[3][10] = "Z"  # line 5: chosen_position
    f = write_csv(tmp_path / "r.csv", WEB_HEADER, rows)
    with pytest.raises(InvalidRows) as caught:
        read_responses([f], kit=record)
    assert [(e.file, e.line, e.field) for e in caught.value.errors] == [(f, 3, "response_ms"), (f, 5, "chosen_position")]
    assert str(caught.value).startswith("2 invalid response rows:\n  ")


def test_simulate_command(tmp_path):
    rng = np.random.default_rng(5)
    truth = write_csv(tmp_path / "truth.csv", ["item_id", "score"], [[f"v{i}", rng.normal()] for i in range(50)])
    res = run("survey", "simulate", "--truth", truth, "--runs", 80, "--seed", 2, "-o", tmp_path / "sim.json")
    report = json.loads(res.output)
    assert report["spearman"]["min"] > 0.8 and report["runs_reaching_target"] == 80
    assert report["seed"] == 2 and report["parameters"]["runs"] == 80
    assert json.loads((tmp_path / "sim.json").read_text()) == report
    bad = write_csv(tmp_path / "bad.csv", ["item_id", "score"], [["a", 1], ["b", "x"]])
    res = run("survey", "simulate", "--truth", bad, ok=False)
    assert res.exit_code == 1 and "bad.csv, line 3: field 'score' must be a number" in res.output
