"""What keeps survey data honest: the paper kit, ingest's guards, fit guards and plots,
design guidance, and the measure-definition version."""

import csv
import json
import os
from pathlib import Path
import shutil

import numpy as np
import pyarrow.parquet as pq
import pytest

from survey_helpers import WEB_HEADER, build_dataset, run, web_rows, write_csv
from vaserender.core.measures import MEASURE_VERSION
from vaserender.survey.fit import logit_weights
from vaserender.survey.protocol import trials_needed

NAMES = ("birkhoff_original", "curvature_abs", "inflection_spacing", "few_points", "product_of_distances",
         "smoothness", "end_angles", "balance", "centre_of_mass")


@pytest.fixture(scope="module")
def kit(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("guards")
    ds = build_dataset(tmp)
    run("survey", "kit", ds, "-o", tmp / "kit", "--seed", 3, "--trials", 30, "--recovery", 0)
    return tmp, json.loads((tmp / "kit" / "kit.json").read_text())


def flat(rows):
    return [[str(v) for v in r] for r in rows]


# --- the paper kit -----------------------------------------------------------------

def test_paper_kit_is_a_vector_pdf_with_the_kit_id_and_paper_instructions_on_every_page(kit):
    from pypdf import PdfReader
    from PIL import Image

    tmp, record = kit
    reader = PdfReader(tmp / "kit" / "print" / "survey.pdf")
    pages = reader.pages
    n = len(pages)
    assert n == 1 + 8 + 1  # instructions, 32 trials four a page, one answer sheet
    for k, page in enumerate(pages, start=1):
        text = page.extract_text()
        assert f"kit {record['kit_id']}" in text and f"page {k} of {n}" in text, k
        assert not any(word in text.lower() for word in ("click", "download", "closing this page", "screen")), k
        box = page.mediabox
        assert (round(float(box.width)), round(float(box.height))) == (595, 842)  # A4
    intro = pages[0].extract_text()
    assert "circle the letter" in intro and "answer sheet" in intro and "hand the booklet" in intro
    trials = "".join(p.extract_text() for p in pages[1:-1])
    assert all(f"Trial {t['trial']}" in trials for t in record["trials"])
    checks = [t for t in record["trials"] if t["attention"]]
    assert all(f"circle {t['attention']} on the answer sheet" in trials for t in checks)
    sheet = pages[-1].extract_text()
    assert "Answer sheet" in sheet and "Participant code" in sheet
    assert all(f"\n{t['trial']}\nA\nB\nC\nD\n" in sheet for t in record["trials"])  # one row per trial
    # the vases are embedded at the dataset's own resolution, not resampled
    source = Image.open(tmp / "ds" / record["items"][0]["file_name"])
    images = pages[1].images
    assert len(images) == 16 and all(im.image.size == source.size for im in images)
    with open(tmp / "kit" / "print" / "answers_template.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["kit_id", "participant", "trial", "choice", "design_education"]
    assert {r["kit_id"] for r in rows} == {record["kit_id"]} and len(rows) == len(record["trials"])


def test_paper_answers_of_another_kit_are_refused(kit, tmp_path):
    tmp, record = kit
    run("survey", "kit", tmp / "ds", "-o", tmp_path / "other", "--seed", 4, "--trials", 30, "--print", "--recovery", 0)
    other = json.loads((tmp_path / "other" / "kit.json").read_text())
    assert other["kit_id"] != record["kit_id"]
    sheet = tmp_path / "other" / "print" / "answers_template.csv"
    rows = [[other["kit_id"], "S1", t["trial"], t["attention"] or "A", ""] for t in other["trials"]]
    f = write_csv(tmp_path / "sheet.csv", next(csv.reader(open(sheet))), rows)
    res = run("survey", "ingest", f, "--kit", tmp / "kit", "-o", tmp_path / "r", ok=False)
    assert res.exit_code == 1 and "answers of another kit" in res.output and other["kit_id"] in res.output
    run("survey", "ingest", f, "--kit", tmp_path / "other", "-o", tmp_path / "r")
    assert json.loads((tmp_path / "r" / "results.json").read_text())["counts"]["scored_trials"] == 30


# --- ingest guards -----------------------------------------------------------------

def answers(record, participant="P", seed=1, **kw):
    return web_rows(record, participant=participant, utility={i["image_id"]: 0 for i in record["items"]},
                    rng=np.random.default_rng(seed), **kw)


def test_a_trial_outside_the_session_is_an_error(kit, tmp_path):
    tmp, record = kit
    rows = answers(record)
    rows[3][5] = 99
    f = write_csv(tmp_path / "w.csv", WEB_HEADER, rows)
    res = run("survey", "ingest", f, "--kit", tmp / "kit", "-o", tmp_path / "r", ok=False)
    assert "w.csv, line 5: field 'trial' = 99 is outside the session (screens 1..32)" in res.output


def test_an_incomplete_session_is_a_warning_with_counts(kit, tmp_path):
    tmp, record = kit
    rows = answers(record)[:17]
    f = write_csv(tmp_path / "cut.csv", WEB_HEADER, rows)
    res = run("survey", "ingest", f, "--kit", tmp / "kit", "-o", tmp_path / "r")
    assert "participant 'P' (web): incomplete session, 17 of 32 screens in the files (15 missing: 18-32)" in res.output
    full = write_csv(tmp_path / "full.csv", WEB_HEADER, answers(record))
    assert "incomplete session" not in run("survey", "ingest", full, "--kit", tmp / "kit", "-o", tmp_path / "r2").output


def test_exclusions_are_named_before_nothing_is_left(kit, tmp_path):
    tmp, record = kit
    f = write_csv(tmp_path / "w.csv", WEB_HEADER, answers(record, fail_checks=True))
    res = run("survey", "ingest", f, "--kit", tmp / "kit", "-o", tmp_path / "r", ok=False)
    checks = [t for t in record["trials"] if t["attention"]]
    assert res.exit_code == 1 and "no trials left to score" in res.output
    assert "participant 'P' failed 2 of 2 attention checks" in res.output
    for t in checks:
        assert f"trial {t['trial']}: asked {t['attention']}, chose " in res.output


def test_repeated_and_identical_files_are_reported_once(kit, tmp_path):
    tmp, record = kit
    a = write_csv(tmp_path / "a.csv", WEB_HEADER, answers(record))
    b = tmp_path / "copy-of-a.csv"
    shutil.copyfile(a, b)
    res = run("survey", "ingest", a, a, b, "--kit", tmp / "kit", "-o", tmp_path / "r")
    assert res.output.count("given more than once") == 1 and res.output.count("identical to") == 1
    assert f"{b}: identical to {a}; skipped" in res.output and "repeats" not in res.output
    out = json.loads((tmp_path / "r" / "results.json").read_text())
    assert out["counts"]["scored_trials"] == 30 and len(out["files"]) == 1


@pytest.mark.parametrize("name", ["P\x00", "P\x1b[31m", "P\u202e1", "P\nQ"])
def test_control_characters_in_participant_codes_are_refused(kit, tmp_path, name):
    tmp, record = kit
    rows = answers(record)
    rows[2][0] = name
    f = write_csv(tmp_path / "w.csv", WEB_HEADER, rows)
    res = run("survey", "ingest", f, "--kit", tmp / "kit", "-o", tmp_path / "r", ok=False)
    assert res.exit_code == 1 and "field 'participant' holds control characters" in res.output, res.output
    assert "Traceback" not in res.output


@pytest.mark.parametrize("edit, message", [
    (lambda k: k["trials"][0]["items"].__setitem__(0, k["trials"][1]["items"][1]), "edited after the kit was made"),
    (lambda k: k["items"][0]["standardised"].__setitem__("smoothness", 9.0), "edited after the kit was made"),
    (lambda k: k.__setitem__("trials", {"a": 1}), "'trials' must be a list"),
    (lambda k: k["items"].__setitem__(0, "x"), "items[0] must be an object"),
    (lambda k: k["trials"][2].__setitem__("items", ["nope"] * 4), "trials[2] must have"),
    (lambda k: k.pop("kit_id"), "'kit_id' must be a non-empty string"),
])
def test_a_tampered_kit_gives_a_clean_error(kit, tmp_path, edit, message):
    tmp, record = kit
    shutil.copytree(tmp / "kit", tmp_path / "kit")
    doc = json.loads((tmp_path / "kit" / "kit.json").read_text())
    edit(doc)
    (tmp_path / "kit" / "kit.json").write_text(json.dumps(doc))
    f = write_csv(tmp_path / "w.csv", WEB_HEADER, answers(record))
    res = run("survey", "ingest", f, "--kit", tmp_path / "kit", "-o", tmp_path / "r", ok=False)
    assert res.exit_code == 1 and message in res.output and "kit.json" in res.output, res.output


@pytest.fixture(scope="module")
def results(kit, tmp_path_factory):
    tmp, record = kit
    out = tmp_path_factory.mktemp("results")
    files = [write_csv(out / f"w{p}.csv", WEB_HEADER, answers(record, participant=f"P{p}", seed=p)) for p in range(3)]
    run("survey", "ingest", *files, "--kit", tmp / "kit", "-o", out / "res")
    return out / "res"


@pytest.mark.parametrize("file, change, message", [
    ("results.json", lambda t: t.replace('"vaserender-survey-results"', '"other"'), "not a vaserender survey results file"),
    ("results.json", lambda t: "{", "not valid JSON"),
    ("items.jsonl", lambda t: t.replace('"strength": ', '"strength": "x", "was": ', 1), "field 'strength' must be a finite number"),
    ("items.jsonl", lambda t: t.replace('"image_id": ', '"image_id": 3, "was": ', 1), "field 'image_id' must be a non-empty string"),
    ("items.jsonl", lambda t: "[1, 2]\n" + t, "expected a JSON object"),
    ("choices.jsonl", lambda t: t.replace('"chosen": ', '"chosen": 7, "was": ', 1), "field 'chosen' must be a slot 0..3"),
    ("choices.jsonl", lambda t: t.replace('"items": [', '"items": ["ghost", ', 1), "names an unknown item 'ghost'"),
    ("choices.jsonl", None, "no such file"),
])
def test_malformed_results_folders_give_clean_errors(results, tmp_path, file, change, message):
    shutil.copytree(results, tmp_path / "res")
    path = tmp_path / "res" / file
    if change is None:
        path.unlink()
    else:
        path.write_text(change(path.read_text()))
    res = run("weights", "fit", tmp_path / "res", "-o", tmp_path / "w.json", ok=False)
    assert res.exit_code == 1 and message in res.output and file in res.output, res.output
    assert not (tmp_path / "w.json").exists()


def test_plot_to_a_read_only_folder_keeps_the_weights_file(results, tmp_path):
    if os.geteuid() == 0:
        pytest.skip("root writes into read-only folders")  # pragma: no cover
    locked = tmp_path / "locked"
    locked.mkdir()
    (tmp_path / "w.json").write_text("old")
    locked.chmod(0o500)
    try:
        res = run("weights", "fit", results, "-o", tmp_path / "w.json", "--plot", locked / "p.png", ok=False)
    finally:
        locked.chmod(0o700)
    assert res.exit_code == 1 and "Permission denied" in res.output and "Traceback" not in res.output
    assert (tmp_path / "w.json").read_text() == "old"


def test_plot_into_a_file_path_keeps_the_weights_file(results, tmp_path):
    (tmp_path / "w.json").write_text("old")
    (tmp_path / "blocker").write_text("a file, not a folder")
    res = run("weights", "fit", results, "-o", tmp_path / "w.json", "--plot", tmp_path / "blocker" / "p.png", ok=False)
    assert res.exit_code == 1 and "Traceback" not in res.output, res.output
    assert (tmp_path / "w.json").read_text() == "old"


# --- fit guards and honest plots ---------------------------------------------------

def simulated(rng, n_trials, weights):
    features = rng.normal(size=(n_trials, 4, len(weights)))
    chosen = np.argmax(features @ np.asarray(weights) + rng.gumbel(size=(n_trials, 4)), axis=1)
    return features, chosen


def test_fit_guard_speaks_on_noise_and_on_too_few_data():
    rng = np.random.default_rng(40)
    features = rng.normal(size=(400, 4, 9))
    noise = logit_weights(names=NAMES, features=features, chosen=rng.integers(0, 4, size=400))
    assert any("no weight is distinguishable from 0" in n for n in noise.notes)
    assert noise.summary["trustworthy"] is False and noise.summary["likelihood_ratio_p"] >= 0.05
    few = logit_weights(names=NAMES, features=features[:20], chosen=rng.integers(0, 4, size=20))
    assert any("too few data: 20 trials for 9 measures" in n for n in few.notes)


def test_fit_guard_stays_quiet_on_choices_from_known_weights():
    rng = np.random.default_rng(41)
    features, chosen = simulated(rng, 600, [0.2, 0.1, 0.15, -0.3, 0.05, 0.5, 0.4, 0.2, 0.0])
    fit = logit_weights(names=NAMES, features=features, chosen=chosen)
    assert fit.notes == () and fit.summary["trustworthy"] is True


def test_weights_fit_states_the_guard_on_stderr_and_in_notes(results, tmp_path):
    res = run("weights", "fit", results, "-o", tmp_path / "w.json")  # 3 participants choosing at random
    doc = json.loads((tmp_path / "w.json").read_text())
    assert any("no weight is distinguishable from 0" in n for n in doc["notes"])
    assert "note: no weight is distinguishable from 0" in res.output
    assert doc["summary"]["trustworthy"] is False


def test_partial_effect_panels_agree_with_the_joint_weights(kit, tmp_path):
    from vaserender.survey.results import fit_weights

    tmp, record = kit
    rng = np.random.default_rng(42)
    true = {"smoothness": 1.2, "end_angles": -0.9, "birkhoff_original": 0.6}
    utility = {it["image_id"]: sum(w * it["standardised"][m] for m, w in true.items()) for it in record["items"]}
    files = [write_csv(tmp_path / f"w{p}.csv", WEB_HEADER, web_rows(record, participant=f"P{p}", utility=utility, rng=rng))
             for p in range(25)]
    run("survey", "ingest", *files, "--kit", tmp / "kit", "-o", tmp_path / "res")
    fit, doc, panels = fit_weights([tmp_path / "res"], method="logit")
    assert fit.summary["trustworthy"] is True
    for panel in panels:
        assert panel.slope == fit.weights[panel.name]  # the line drawn is the joint weight
        d = fit.details[panel.name]
        if d["p_value"] is not None and d["p_value"] < 0.01:
            slope = np.polyfit(panel.x, panel.y, 1)[0]  # and the points follow it
            assert np.sign(slope) == np.sign(panel.slope), panel.name
    for name, w in true.items():
        assert np.sign(fit.weights[name]) == np.sign(w)
    res = run("weights", "fit", tmp_path / "res", "-o", tmp_path / "w.json", "--plot", tmp_path / "p.png")
    assert "no weight is distinguishable" not in res.output
    from PIL import Image

    assert Image.open(tmp_path / "p.png").size[0] >= 1000


# --- design guidance ---------------------------------------------------------------

def test_kit_warns_about_unshown_items_and_reports_the_trials_needed(kit, tmp_path):
    tmp, record = kit
    res = run("survey", "kit", tmp / "ds", "-o", tmp_path / "k", "--trials", 4, "--seed", 1)
    assert "warning: 8 of 24 items appear in no trial of the booklet and balanced design (4 trials of 4): " \
           "use --trials 6 or more" in res.output
    assert "a web session of 4 trials shows at most 16 of the 24 items" in res.output
    doc = json.loads((tmp_path / "k" / "kit.json").read_text())
    truth = np.random.default_rng(1).standard_normal(24)
    plan = trials_needed(truth, spearman=0.8, share=0.95, seed=1)
    assert doc["plan"]["trials"] == plan.trials and plan.reached >= 0.95
    assert f"Spearman >= 0.8 in 95% of 100 simulated sessions of 24 items: {plan.trials}" in res.output
    assert "is short of the" in res.output  # 4 trials are fewer than needed
    res = run("survey", "kit", tmp / "ds", "-o", tmp_path / "k2", "--trials", 40, "--seed", 1)
    assert "appear in no trial" not in res.output and "is short of" not in res.output


def test_trials_needed_is_the_smallest_length_that_meets_the_target():
    truth = np.random.default_rng(7).standard_normal(16)
    plan = trials_needed(truth, spearman=0.8, share=0.9, runs=40, seed=3)
    from vaserender.survey.protocol import SimulationParams, simulate

    def share(n):
        r = simulate(truth, params=SimulationParams(runs=40, target_std=np.inf, max_trials=n), rng=np.random.default_rng(3))
        return np.mean(r.spearman >= 0.8)

    assert share(plan.trials) >= 0.9 and share(plan.trials - 1) < 0.9


def test_views_per_screen_one_keeps_a_vases_views_apart(kit, tmp_path):
    tmp, record = kit
    vase = {it["image_id"]: it["vase_id"] for it in record["items"]}
    shared = sum(len({vase[i] for i in t["items"]}) < 4 for t in record["trials"])
    assert record["parameters"]["views_per_screen"] == "any" and shared > 0  # SPEC §8: separate items may meet
    run("survey", "kit", tmp / "ds", "-o", tmp_path / "k", "--trials", 30, "--seed", 3, "--views-per-screen", "one",
        "--recovery", 0)
    doc = json.loads((tmp_path / "k" / "kit.json").read_text())
    assert all(len({vase[i] for i in t["items"]}) == 4 for t in doc["trials"])
    counts = np.unique([i for t in doc["trials"] if not t["attention"] for i in t["items"]], return_counts=True)[1]
    assert counts.max() - counts.min() <= 2  # still about balanced


# --- the measure-definition version ------------------------------------------------

def old_dataset(ds: Path, to: Path) -> Path:
    """A copy of ``ds`` as a vaserender without measure versions wrote it (no column, no job key)."""
    shutil.copytree(ds, to)
    table = pq.read_table(to / "images.parquet")
    pq.write_table(table.drop_columns(["measure_version"]), to / "images.parquet")
    job = json.loads((to / "job.json").read_text())
    job.pop("measure_version", None)
    (to / "job.json").write_text(json.dumps(job))
    return to


def test_measure_versions_are_recorded_reported_and_never_combined(kit, tmp_path):
    tmp, record = kit
    assert record["measure_version"] == MEASURE_VERSION  # the dataset records the version it was measured with
    old = old_dataset(tmp / "ds", tmp_path / "old")
    res = run("survey", "kit", tmp / "ds", "-o", tmp_path / "k2", "--trials", 30, "--seed", 3, "--recovery", 0)
    assert "measure version" not in res.output
    res = run("survey", "kit", old, "-o", tmp_path / "k1", "--trials", 30, "--seed", 3, "--recovery", 0)
    assert f"the dataset's measures are of measure version 1, this vaserender's are version {MEASURE_VERSION}" in res.output
    k1 = json.loads((tmp_path / "k1" / "kit.json").read_text())
    assert k1["measure_version"] == 1 and k1["kit_id"] != record["kit_id"]
    for name, doc, kit_dir in (("r1", k1, tmp_path / "k1"), ("r2", record, tmp / "kit")):
        f = write_csv(tmp_path / f"{name}.csv", WEB_HEADER, answers(doc))
        res = run("survey", "ingest", f, "--kit", kit_dir, "-o", tmp_path / name)
        assert ("measure version 1" in res.output) == (name == "r1")
    assert json.loads((tmp_path / "r2" / "results.json").read_text())["measure_version"] == MEASURE_VERSION
    res = run("weights", "fit", tmp_path / "r1", tmp_path / "r2", "-o", tmp_path / "w.json", ok=False)
    assert res.exit_code == 1 and "cannot combine results of different measure versions" in res.output
    run("weights", "fit", tmp_path / "r2", "-o", tmp_path / "w.json")
    assert json.loads((tmp_path / "w.json").read_text())["measure_version"] == MEASURE_VERSION


# --- evolve with fitted weights ----------------------------------------------------

def test_evolve_states_the_few_points_weight_and_can_keep_it(tmp_path):
    weights = {"weights": {n: 0.1 for n in NAMES} | {"few_points": 0.42}}
    w = tmp_path / "w.json"
    w.write_text(json.dumps(weights))
    res = run("evolve", "--weights", w, "--generations", 1, "--population", 4, "--seed", 5, "-o", tmp_path / "a.jsonl")
    drawn = json.loads((tmp_path / "a.run.json").read_text())["weights"]["few_points"]
    assert drawn != 0.42 and f"few_points weight {drawn:.4f}, drawn as 0.42 + 0.0833 x N(0, 1)" in res.output
    res = run("evolve", "--weights", w, "--generations", 1, "--population", 4, "--seed", 5, "--few-points-as-is",
              "-o", tmp_path / "b.jsonl")
    assert json.loads((tmp_path / "b.run.json").read_text())["weights"]["few_points"] == 0.42
    assert "few_points weight 0.4200, used as given" in res.output
    bad = run("evolve", "--weights", w, "--seed", 5, "--few-points-as-is", "--few-points-base", 0.3, "-o",
              tmp_path / "c.jsonl", ok=False)
    assert bad.exit_code != 0 and "excludes --few-points-base" in bad.output


# --- rendering grade ----------------------------------------------------------------

def test_a_kit_warns_when_its_pictures_are_below_survey_grade():
    from vaserender.survey.kit import rendering_grade

    assert "below survey grade" in rendering_grade({"spec": {"quality": "draft", "size": 512}})
    assert rendering_grade({"spec": {"quality": "fine", "size": 512}}) is None
    assert "dissolves" in rendering_grade({"spec": {"quality": "fine", "size": 32}})
    assert "cannot tell" in rendering_grade({"spec": {"quality": "no-such-preset", "size": 512}})
