import json

import pytest
from click.testing import CliRunner

from vaserender.cli import main


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def lines(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_help_lists_commands_without_heavy_imports():
    import subprocess
    import sys

    code = "import sys; from vaserender.cli import main; main(['--help'])"
    probe = f"{code}"
    out = subprocess.run([sys.executable, "-c", probe + "\n"], capture_output=True, text=True)
    assert "sample" in out.stdout and "evolve" in out.stdout
    check = subprocess.run(
        [sys.executable, "-c", "import sys\nfrom vaserender.cli import main\ntry:\n main(['--help'])\nexcept SystemExit: pass\n"
         "print(sorted(m for m in ('mitsuba','drjit','trimesh','scipy','numpy') if m in sys.modules))"],
        capture_output=True, text=True)
    assert check.stdout.strip().endswith("[]")


def test_sample_measure_evolve_round_trip(tmp_path):
    out = tmp_path / "r.jsonl"
    assert run("sample", "-n", 30, "--seed", 4, "-o", out).exit_code == 0
    rows = lines(out)
    assert len(rows) == 30 and set(rows[0]) >= {"id", "x", "breaks"}
    assert len(rows[0]["x"]) == 5 and len(rows[0]["breaks"]) == 3
    again = tmp_path / "r2.jsonl"
    run("sample", "-n", 30, "--seed", 4, "-o", again)
    assert again.read_text() == out.read_text()

    m = tmp_path / "m.jsonl"
    assert run("measure", out, "-o", m, "--weights", "first").exit_code == 0
    mrows = lines(m)
    assert [r["id"] for r in mrows] == [r["id"] for r in rows]
    assert set(mrows[0]["measures"]) >= {"birkhoff_modified", "centre_of_mass", "n_points"}
    for r in mrows:  # one record, two views: the preferred one is the higher orientation score
        better = "upright" if r["orientation_score"] >= r["orientation_score_inverted"] else "inverted"
        assert r["preferred_orientation"] == better
    assert {"style_score", "orientation_score", "standardised"} <= set(mrows[0])

    e = tmp_path / "e.jsonl"
    res = run("evolve", "--method", "final", "--generations", 10, "--seed", 3, "-o", e)
    assert res.exit_code == 0, res.output
    erows = lines(e)
    assert len(erows) == 20 and [r["rank"] for r in erows] == list(range(20))
    assert all(a["fitness"] >= b["fitness"] for a, b in zip(erows, erows[1:]))
    # The rows are the records the run scored (a vase turned after scoring keeps its style score).
    assert all(r["fitness"] == r["style_score"] and r["source"] == "evolved" for r in erows)
    record = json.loads((tmp_path / "e.run.json").read_text())
    assert record["seed"] == 3 and record["method"] == "final"
    assert len(record["history"]["best"]) == 11 and "numpy" in record["software"]
    assert record["parameters"]["population"] == 20 and "few_points" in record["weights"]

    # A weights file written by hand (or by `weights fit`) drives evolution too.
    w = tmp_path / "w.json"
    w.write_text(json.dumps({"smoothness": 1.0, "end_angles": 0.5}))
    assert run("evolve", "--weights", w, "--generations", 3, "--seed", 1, "-o", tmp_path / "w_e.jsonl").exit_code == 0
    # Parquet output.
    assert run("sample", "-n", 5, "--seed", 1, "-o", tmp_path / "r.parquet").exit_code == 0
    assert run("measure", tmp_path / "r.parquet", "-o", tmp_path / "m.parquet").exit_code == 0


@pytest.mark.parametrize(
    "content, message",
    [
        ('{"x": [0,0,0,0,0], "breaks": [0,0,0]}\nnot json\n', "line 2: not valid JSON"),
        ('{"x": [0,0,0,0,0], "breaks": [0,0,0]}\n\n{"x": [0,0,0,0], "breaks": [0,0,0]}\n', "line 3: field 'x'"),
        ('{"x": [0,0,NaN,0,0], "breaks": [0,0,0]}\n', "line 1: field 'x[2]' = NaN is not a number"),
        ('{"x": [0,0,0,0,0], "breaks": [0,60,0]}\n', "line 1: field 'breaks[1]' = 60 is out of range"),
        ('{"x": [0,0,0,0,0], "breaks": [0,0,0], "id": "a"}\n{"x": [1,0,0,0,0], "breaks": [0,0,0], "id": "a"}\n', "line 2: field 'id' 'a' repeats line 1"),
        ('[1, 2]\n', "line 1: expected a JSON object"),
    ],
)
def test_bad_input_names_file_line_field_and_writes_nothing(tmp_path, content, message):
    bad = tmp_path / "bad.jsonl"
    bad.write_text(content)
    out = tmp_path / "out.jsonl"
    res = run("measure", bad, "-o", out)
    assert res.exit_code != 0
    assert "bad.jsonl" in res.output and message in res.output
    assert not out.exists() and list(tmp_path.iterdir()) == [bad]


def test_failures_keep_previous_output(tmp_path):
    out = tmp_path / "out.jsonl"
    out.write_text("previous\n")
    res = run("measure", tmp_path / "missing.jsonl", "-o", out)
    assert res.exit_code != 0 and "missing.jsonl: no such file" in res.output
    res = run("measure", tmp_path / "missing.jsonl", "-o", out, "--weights", "best")
    assert res.exit_code != 0 and "unknown weights 'best'" in res.output
    res = run("evolve", "--weights", "nope", "--seed", 1, "-o", out)
    assert res.exit_code != 0 and "unknown weights 'nope'" in res.output
    assert out.read_text() == "previous\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.jsonl"]


def test_bad_options_exit_non_zero(tmp_path):
    assert run("sample", "-n", 0, "--seed", 1, "-o", tmp_path / "a.jsonl").exit_code == 2
    assert run("evolve", "--method", "random", "--seed", 1, "-o", tmp_path / "a.jsonl").exit_code == 2
    res = run("sample", "-n", 3, "--seed", 1, "-o", tmp_path / "a.txt")
    assert res.exit_code == 1 and "must end in .jsonl or .parquet" in res.output


def test_outputs_are_ordinary_readable_files(tmp_path):
    import os
    import stat

    old = os.umask(0o022)
    try:
        out = tmp_path / "r.jsonl"
        assert run("sample", "-n", 2, "--seed", 1, "-o", out).exit_code == 0
    finally:
        os.umask(old)
    assert stat.S_IMODE(out.stat().st_mode) == 0o644


def test_sample_spanning_picks_viable_vases_spread_over_the_measures(tmp_path):
    import numpy as np

    from vaserender import io
    from vaserender.core.evaluate import evaluate
    from vaserender.core.genotype import from_records
    from vaserender.core.scores import FINAL

    out = tmp_path / "control.jsonl"
    assert run("sample", "-n", 8, "--seed", 3, "--spanning", "-o", out).exit_code == 0
    rows = lines(out)
    assert len(rows) == 8 and {r["source"] for r in rows} == {"control"}
    picked = evaluate(from_records(rows), weights=FINAL, standardisation=io.load_standardisation())
    assert not picked.exceeds_max_radius.any()
    plain = tmp_path / "random.jsonl"
    run("sample", "-n", 8, "--seed", 3, "-o", plain)
    random = evaluate(from_records(lines(plain)), weights=FINAL, standardisation=io.load_standardisation())

    def spread(e):
        return float(np.mean([np.std(e.upright.standardised[k]) for k in FINAL.values]))

    assert spread(picked) > spread(random)


def test_spanning_indices_start_central_then_take_the_farthest():
    import numpy as np

    from vaserender.search.spanning import spanning_indices

    points = np.array([[0.0], [4.0], [5.0], [6.0], [10.0], [9.0]])
    assert spanning_indices(points, 4).tolist() == [3, 0, 4, 1]  # mean 5.67: 6, then 0, 10, 4
    with pytest.raises(ValueError, match="count must be in 1..6"):
        spanning_indices(points, 7)


def test_records_name_their_measure_version_and_an_old_table_is_refused(tmp_path):
    from vaserender.core.measures import MEASURE_VERSION
    from vaserender.io import standardisation_file

    vases = tmp_path / "r.jsonl"
    run("sample", "-n", 4, "--seed", 2, "-o", vases)
    m = tmp_path / "m.jsonl"
    assert run("measure", vases, "-o", m).exit_code == 0
    assert {r["measure_version"] for r in lines(m)} == {MEASURE_VERSION}
    e = tmp_path / "e.jsonl"
    assert run("evolve", "--generations", 2, "--seed", 1, "-o", e).exit_code == 0
    assert json.loads((tmp_path / "e.run.json").read_text())["measure_version"] == MEASURE_VERSION
    assert {r["measure_version"] for r in lines(e)} == {MEASURE_VERSION}
    # A table of measure version 1 describes other numbers: refused, with the way out, nothing written.
    old = standardisation_file(1)
    for args in (("measure", vases, "-o", tmp_path / "old.jsonl"),
                 ("evolve", "--generations", 2, "--seed", 1, "-o", tmp_path / "old.jsonl")):
        res = CliRunner().invoke(main, [str(a) for a in args] + ["--standardisation", str(old)])
        assert res.exit_code == 1 and "measure version 1" in res.output and "vaserender calibrate" in res.output
        assert not (tmp_path / "old.jsonl").exists()


def test_select_ranks_one_measure_version_and_rescoring_brings_the_current_one(tmp_path):
    from vaserender.core.measures import MEASURE_VERSION

    e = tmp_path / "e.jsonl"
    run("evolve", "--generations", 2, "--seed", 1, "-o", e)
    rows = lines(e)
    mixed = tmp_path / "mixed.jsonl"
    old = {**rows[1], "measure_version": 1, "measures": {}}
    mixed.write_text("\n".join(json.dumps(r) for r in [rows[0], old] + rows[2:]) + "\n")
    res = CliRunner().invoke(main, ["select", str(mixed), "-k", "3", "-o", str(tmp_path / "s.jsonl")])
    assert res.exit_code == 1 and "measure versions 1, 2 cannot be ranked together" in res.output
    assert run("select", e, "-k", 3, "-o", tmp_path / "plain.jsonl").exit_code == 0
    assert run("select", mixed, "-k", 3, "--weights", "final", "-o", tmp_path / "s.jsonl").exit_code == 0
    picked = lines(tmp_path / "s.jsonl")
    assert {r["measure_version"] for r in picked} == {MEASURE_VERSION}
    assert all(r["measures"] and r["fitness"] == r["style_score"] for r in picked)  # the fresh record
