"""``vaserender reproduce``: SPEC §10's facts, the report's structure and what its rows mean."""

import json

import pytest
from click.testing import CliRunner
from PIL import Image

from vaserender import io
from vaserender.bench.fidelity import (FidelityParams, converged_design, few_points_effect, runs, wide_vases)
from vaserender.cli import main
from vaserender.core.genotype import Genotypes
from vaserender.core.measures import MEASURE_VERSION, measures
from vaserender.core.profile import profiles
from vaserender.core.scores import FINAL
from vaserender.errors import ParameterError

from conftest import make

TABLE = io.load_standardisation()
KEYS = ["n_distribution", "break_share", "table_a", "birkhoff_corners", "wide_vases", "final_orientation",
        "few_points", "survey_recovery", "evolved_corners"]


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    folder = tmp_path_factory.mktemp("reproduce")
    res = CliRunner().invoke(main, ["reproduce", "--quick", "-o", str(folder / "report.json"),
                                    "--sheets", str(folder / "sheets")], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    return res.output, json.loads((folder / "report.json").read_text()), folder / "sheets"


def test_the_report_records_what_it_measured_with(quick):
    _, report, _ = quick
    assert report["quick"] is True and "quick" in report["note"]
    assert report["measure_version"] == MEASURE_VERSION == report["standardisation"]["measure_version"]
    assert report["seeds"] == [0, 1, 2] and report["parameters"]["generations"] == 30
    assert report["parameters"]["evolution"]["population"] == 20 and "numpy" in report["software"]
    assert [r["key"] for r in report["rows"]] == KEYS
    for row in report["rows"]:
        assert set(row) == {"key", "fact", "published", "measured", "criterion", "reproduced", "values"}
        assert isinstance(row["reproduced"], bool) and row["criterion"] and row["measured"]
    assert report["reproduced"] == sum(r["reproduced"] for r in report["rows"]) and report["facts"] == 9


def test_the_quick_rows_mean_what_they_say(quick):
    _, report, _ = quick
    rows = {r["key"]: r for r in report["rows"]}
    n = rows["n_distribution"]
    assert n["reproduced"] and n["values"]["p"] > 0.05 and sum(n["values"]["pooled"]) == 1000
    assert rows["break_share"]["reproduced"] and abs(rows["break_share"]["values"]["share"] - 0.488) < 0.02
    fp = rows["few_points"]["values"]
    assert fp["weights"] == [-0.9, 0.1, 0.8]
    assert fp["mean_n"][0] > fp["mean_n"][1] > fp["mean_n"][2]  # low weight: complex; high: simple
    assert rows["few_points"]["reproduced"]
    a = rows["table_a"]["values"]
    assert rows["table_a"]["reproduced"] and a["five_points"] == a["flared_rim"] == 1.0
    assert a["mean_difference_best"] < a["mean_difference_random"] / 2  # one design
    wide = rows["wide_vases"]["values"]["median_max_radius"]
    assert wide["constrained"] <= 2 and wide["lifted"] > 4 and wide["lifted_balance_0"] < wide["lifted"]
    assert rows["survey_recovery"]["values"]["items"] == 60


def test_the_table_on_stdout_and_the_sheets(quick):
    text, report, sheets = quick
    assert text.startswith(f"SPEC §10 reproduced: {report['reproduced']} of 9 facts")
    assert "quick" in text.splitlines()[0] and "criteria:" in text
    table = text.split("criteria:")[0]
    verdicts = [w for line in table.splitlines() for w in line.split() if w in ("yes", "NO")]
    assert verdicts == ["yes" if r["reproduced"] else "NO" for r in report["rows"]]
    for row in report["rows"]:
        assert row["criterion"] in text
    assert sorted(p.name for p in sheets.iterdir()) == ["few-points.png", "table-a.png"]
    assert report["sheets"]["files"] == ["few-points.png", "table-a.png"]
    # One row per few_points weight, one column per seed (contact_sheet_image's 180 px cells).
    assert Image.open(sheets / "few-points.png").size == (3 * 180, 30 + 3 * (180 + 34))
    assert Image.open(sheets / "table-a.png").size == (3 * 180, 30 + 180 + 34)


def test_converged_design_tests_each_feature():
    # A waisted vase widening from its foot and flaring at its rim: 5 points, no corner.
    g = Genotypes.concatenate([make([0.0, 2.0, 0.0, -0.5, 2.0]), make([2.0, 0.0, 2.0, 0.0, 2.0]),
                               make([1.0, 1.0, 1.0, 1.0, 1.0]), make([0.0, 2.0, 0.0, -0.5, 2.0], (0, 20, 0))])
    p = profiles(g)
    tests = converged_design(p, measures(g)["n_points"])
    assert tests["base_widens_outward"].tolist() == [True, False, False, True]
    assert tests["flared_rim"].tolist() == [True, True, False, True]
    assert tests["no_corners"].tolist() == [True, True, True, False]
    assert tests["five_points"][2] == False  # noqa: E712 (a cylinder has its 2 end points)


def test_the_criteria_can_fail():
    seeds = (0, 1)
    low = runs(seeds, weights=FINAL, standardisation=TABLE, method="final", generations=20,
               few_points_base=-0.9, few_points_spread=0.0)
    high = runs(seeds, weights=FINAL, standardisation=TABLE, method="final", generations=20,
                few_points_base=0.8, few_points_spread=0.0)
    assert few_points_effect({-0.9: low, 0.8: high}).reproduced
    swapped = few_points_effect({-0.9: high, 0.8: low})  # simple designs at the low weight
    assert not swapped.reproduced and swapped.values["mean_n"][0] < swapped.values["mean_n"][1]
    kept = runs(seeds, weights=FINAL, standardisation=TABLE, method="first", generations=20)
    same = wide_vases(constrained=kept, lifted=kept, no_balance=kept, final_lifted=kept)
    assert not same.reproduced and not same.values["very_wide"]


def test_bad_parameters_are_refused(tmp_path):
    with pytest.raises(ParameterError, match="at least 2 distinct"):
        FidelityParams(seeds=(1, 1))
    with pytest.raises(ParameterError, match="ascending"):
        FidelityParams(few_points_weights=(0.8, 0.1))
    for args, message in ((["--seeds", "3"], "at least 2 distinct"), (["--seeds", "a,b"], "comma-separated integers"),
                          (["-o", str(tmp_path / "r.txt")], "ending in .json")):
        res = CliRunner().invoke(main, ["reproduce", *args])
        assert res.exit_code == 1 and message in res.output
    assert list(tmp_path.iterdir()) == []


def test_a_sheets_folder_that_cannot_be_made_is_refused_before_anything_runs(tmp_path, monkeypatch):
    from vaserender.bench import fidelity

    def must_not_run(params):
        raise AssertionError("the reproduction ran before --sheets was checked")

    monkeypatch.setattr(fidelity, "reproduce", must_not_run)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    res = CliRunner().invoke(main, ["reproduce", "--quick", "--sheets", str(blocker / "sheets")])
    assert res.exit_code == 1 and "is a file, not a folder" in res.output
