import json

import numpy as np
import pytest
from click.testing import CliRunner

from vaserender.errors import ParameterError
from vaserender.search import diversity as dv
from vaserender.cli import main
from vaserender.core.genotype import BREAK_HIGH, BREAK_LOW, sample
from vaserender.io import load_standardisation
from vaserender.core.evaluate import evaluate
from vaserender.core.measures import STYLE_MEASURES
from vaserender.search.map_elites import (
    DESCRIPTORS, SOLUTION_DIM, MapElitesParams, archive_values, decode, encode, map_elites, map_elites_population,
    select,
)
from vaserender.core.scores import FINAL

SMALL = MapElitesParams(emitters=2, batch_size=20, iterations=8, cells=(6, 6))


@pytest.fixture(scope="module")
def table():
    return load_standardisation()


@pytest.fixture(scope="module")
def small_run(table):
    return map_elites(np.random.default_rng(5), params=SMALL, weights=FINAL, standardisation=table)


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def test_encode_decode_round_trip(rng):
    g = sample(rng, 500)
    s = encode(g)
    assert s.shape == (500, SOLUTION_DIM) and (np.abs(s[:, 5:]) <= 1).all()
    assert decode(s) == g


def test_decode_maps_every_break_gene_to_a_valid_break(rng):
    s = rng.uniform(-1, 1, (2000, SOLUTION_DIM))
    s[:5, 5:] = [[0, 0.999999, 1], [-1e-9, 1 / 16, 14.5 / 16], [1, 1, 1], [-1, -1, -1], [0.5, 0.5, 0.5]]
    b = decode(s).breaks
    ok = (b == 0) | ((b >= BREAK_LOW) & (b <= BREAK_HIGH))
    assert ok.all()
    assert b[0].tolist() == [2, 33, 49] and b[1].tolist() == [0, 19, 48] and b[3].tolist() == [0, 0, 0]
    assert ((s[:, 5:] < 0) == (b == 0)).all()
    for k in range(3):  # all 16 nodes of each range are reachable
        assert len(np.unique(b[:, k][b[:, k] > 0])) == 16
    with pytest.raises(ValueError, match=r"shape \(n, 8\)"):
        decode(np.zeros((2, 5)))


def test_run_is_reproducible_from_a_seed(table, small_run):
    again = map_elites(np.random.default_rng(5), params=SMALL, weights=FINAL, standardisation=table)
    assert again.elites == small_run.elites
    assert np.array_equal(again.objective, small_run.objective) and np.array_equal(again.cell, small_run.cell)
    other = map_elites(np.random.default_rng(6), params=SMALL, weights=FINAL, standardisation=table)
    assert not (other.elites == small_run.elites)


def test_archive_fills_cells(small_run):
    r = small_run
    assert r.evaluations == SMALL.evaluations == 320
    cov = r.history["coverage"]
    assert cov[-1] > cov[0] and (np.diff(cov) >= 0).all()  # elitist: never loses a cell
    assert r.coverage == pytest.approx(cov[-1]) and r.coverage > 0.5
    assert len(np.unique(r.cell)) == len(r.elites)  # one elite per cell
    assert (np.diff(r.objective) <= 0).all()  # best first
    assert (np.diff(r.history["best"]) >= 0).all()


def test_elites_carry_the_records_they_were_scored_with(table, small_run):
    r = small_run
    objective, desc = archive_values(r.evaluation, SMALL.descriptors)
    assert np.array_equal(objective, r.objective) and np.allclose(desc, r.descriptors)
    assert np.array_equal(r.orientation, r.evaluation.upright.orientation)
    assert np.array_equal(dv.cell_index(desc, ranges=np.array(SMALL.ranges), cells=np.array(SMALL.cells)), r.cell)
    assert (r.objective > -40).all()
    # Each record is the vase measured one way up: as stored, or (turned after scoring) the other way.
    as_stored = evaluate(r.elites, weights=FINAL, standardisation=table)
    other_way = evaluate(r.elites.flip(), weights=FINAL, standardisation=table)
    def agree(a, b):  # equal up to the last bits of batched floating point
        return np.all([np.isclose(a[k], b[k], rtol=1e-9, atol=1e-9) for k in STYLE_MEASURES], axis=0)

    same, turned = agree(r.evaluation.upright.raw, as_stored.upright.raw), agree(r.evaluation.upright.raw, other_way.upright.raw)
    assert (same | turned).all() and (turned & ~same).any()
    np.testing.assert_allclose(r.evaluation.upright.orientation[~same], other_way.inverted.orientation[~same], rtol=1e-9)
    rows = r.records()
    assert set(rows[0]) >= {"id", "x", "breaks", "fitness", "descriptors", "cell", "cell_index"}
    assert set(rows[0]["descriptors"]) == set(SMALL.descriptors)


def test_orientation_is_corrected_as_in_the_final_method(table):
    def run_with(orientation_flip):
        p = MapElitesParams(emitters=2, batch_size=20, iterations=5, cells=(6, 6), flip=0.0,
                            orientation_flip=orientation_flip)
        return map_elites(np.random.default_rng(3), params=p, weights=FINAL, standardisation=table)

    always = run_with(1.0)
    up, down = always.evaluation.upright.orientation, always.evaluation.inverted.orientation
    # Every stored vase was turned over when its score was negative: O >= 0, or both ways negative.
    assert ((up >= 0) | (down < 0)).all()
    # A turned vase keeps its style score: some elites differ from their measurement as stored.
    fresh = evaluate(always.elites, weights=FINAL, standardisation=table)
    assert not np.allclose(fresh.upright.style, always.evaluation.upright.style, rtol=1e-9, atol=1e-9)
    assert np.array_equal(always.evaluation.upright.style, always.evaluation.inverted.style)
    never = run_with(0.0)
    assert (never.orientation < 0).mean() > (up < 0).mean()


def test_objective_grid(small_run):
    grid = small_run.objective_grid()
    assert grid.shape == SMALL.cells
    assert np.isfinite(grid).sum() == len(small_run.elites)
    assert np.nanmax(grid) == pytest.approx(small_run.objective[0])


def test_selection_from_the_archive_is_diverse(small_run):
    picked = select(small_run, count=10, threshold=10)
    d = dv.pairwise_difference(dv.radii_of(small_run.elites[picked]), invariant=True)
    assert (d[np.triu_indices(len(picked), 1)] >= 10).all()
    assert picked[0] == 0


def test_population_for_a_dataset(table):
    g, records = map_elites_population(np.random.default_rng(2), weights=FINAL, standardisation=table,
                                       params=SMALL, count=6)
    assert len(g) == len(records) <= 6
    assert [r["id"] for r in records] == g.ids()
    assert all(r["source"] == "map-elites" for r in records) and [r["rank"] for r in records] == list(range(len(g)))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"descriptors": ("height_of_nothing",)}, "unknown descriptor 'height_of_nothing'"),
        ({"cells": (4,)}, "cells must be 2 positive integers"),
        ({"ranges": ((0, 1), (2, 1))}, "low < high"),
        ({"emitter": "nope"}, "unknown emitter"),
        ({"orientation_flip": 2.0}, "orientation_flip is a probability"),
        ({"descriptors": ("corners", "corners")}, "repeat"),
    ],
)
def test_bad_parameters(kwargs, message):
    with pytest.raises(ParameterError, match=message):
        MapElitesParams(**kwargs)


def test_every_descriptor_is_finite(rng):
    from vaserender.search.map_elites import descriptor_values
    from vaserender.core.measures import measures
    from vaserender.core.profile import profiles

    g = sample(rng, 300)
    values = descriptor_values(profiles(g), measures(g), tuple(DESCRIPTORS))
    assert np.isfinite(values).all()
    widest = values[:, list(DESCRIPTORS).index("widest_height")]
    assert ((widest >= 0) & (widest <= 1)).all()


def test_bulge_and_taper_read_the_profile(rng):
    """Turning a vase over negates its taper and keeps its bulge; a straight profile has no bulge."""
    from vaserender.search.map_elites import descriptor_values
    from vaserender.core.measures import measures
    from vaserender.core.profile import profiles

    g = sample(rng, 200)
    names = ("bulge", "taper")
    up = descriptor_values(profiles(g), measures(g), names)
    down = descriptor_values(profiles(g.flip()), measures(g.flip()), names)
    np.testing.assert_allclose(down[:, 0], up[:, 0], atol=1e-9)
    np.testing.assert_allclose(down[:, 1], -up[:, 1], atol=1e-9)
    radius = profiles(g).radius
    middle_minus_ends = radius[:, 12:38].mean(1) - np.r_["1", radius[:, :12], radius[:, 38:]].mean(1)
    np.testing.assert_allclose(up[:, 0], middle_minus_ends)
    np.testing.assert_allclose(up[:, 1], radius[:, 25:].mean(1) - radius[:, :25].mean(1))
    assert np.corrcoef(up[:, 1], radius[:, -1] - radius[:, 0])[0, 1] > 0.5  # wider rim: positive taper


def test_cli_map_elites_select_and_pictures(tmp_path):
    from PIL import Image

    out = tmp_path / "archive.jsonl"
    args = ("evolve", "--method", "map-elites", "--seed", 4, "--emitters", 2, "--batch-size", 20,
            "--iterations", 6, "--cells", "6,6", "-o", out, "--plot", tmp_path / "archive.png")
    res = run(*args)
    assert res.exit_code == 0, res.output
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    record = json.loads((tmp_path / "archive.run.json").read_text())
    assert record["method"] == "map-elites" and record["seed"] == 4 and record["evaluations"] == 240
    assert record["archive"]["elites"] == len(rows) and len(record["history"]["coverage"]) == 6
    assert {"descriptors", "cell", "fitness", "measures", "style_score"} <= set(rows[0])
    assert Image.open(tmp_path / "archive.png").size[0] > 200
    first = out.read_text()
    assert run(*args).exit_code == 0 and out.read_text() == first  # same seed, same archive

    picked = tmp_path / "picked.jsonl"
    res = run("select", out, "-k", 5, "-o", picked, "--sheet", tmp_path / "picked.png")
    assert res.exit_code == 0, res.output
    prows = [json.loads(line) for line in picked.read_text().splitlines()]
    assert [r["selection_rank"] for r in prows] == list(range(len(prows)))
    from vaserender.core.genotype import from_records

    d = dv.pairwise_difference(dv.radii_of(from_records(prows)), invariant=True)
    assert (d[np.triu_indices(len(prows), 1)] >= 10).all()
    assert Image.open(tmp_path / "picked.png").size == (900, (180 + 34) * ((len(prows) + 4) // 5) + 30)


def test_cli_bad_input_exits_non_zero_and_writes_nothing(tmp_path):
    out = tmp_path / "a.jsonl"
    for args, message in [
        (("--descriptors", "widest_height,bogus"), "unknown descriptor 'bogus'"),
        (("--cells", "4,x"), "--cells must be comma-separated integers"),
        (("--generations", 5), "--generations applies only to the GA methods"),
        (("--plot", tmp_path / "a.jpg"), "must end in .png"),
    ]:
        res = run("evolve", "--method", "map-elites", "--seed", 1, "-o", out, *args)
        assert res.exit_code != 0 and message in res.output, res.output
    res = run("evolve", "--method", "final", "--seed", 1, "--iterations", 3, "-o", out)
    assert res.exit_code != 0 and "applies only to --method map-elites" in res.output
    assert list(tmp_path.iterdir()) == []

    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"x": [0,0,0,0,0], "breaks": [0,0,0], "fitness": 1}\n{"x": [1,0,0,0,0], "breaks": [0,0,0]}\n')
    res = run("select", bad, "-o", tmp_path / "s.jsonl", "--sheet", tmp_path / "s.png")
    assert res.exit_code != 0 and "line 2: field 'fitness'" in res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.jsonl"]
    # With --weights the file needs no fitness.
    res = run("select", bad, "-o", tmp_path / "s.jsonl", "--weights", "final", "-k", 2)
    assert res.exit_code == 0, res.output


def test_bench_diversity_reports_both_methods_against_both_baselines():
    res = run("bench", "diversity", "--seeds", "1", "--generations", 3, "-k", 4)
    assert res.exit_code == 0, res.output
    report = json.loads(res.output)
    one_run = 20 + 3 * 60
    for baseline, budget in (("population", one_run), ("runs", 4 * one_run)):
        seed = report["runs"][0]["comparisons"][baseline]
        assert seed["ga"]["evaluations"] == budget
        assert budget - 100 < seed["map_elites"]["evaluations"] <= budget
        for key in ("mean_fitness", "mean_pairwise_difference", "distinct_designs", "coverage"):
            assert key in seed["ga"] and key in seed["map_elites"]
        average = report["comparisons"][baseline]
        assert {"fitness_ratio", "pairwise_difference_ratio"} <= set(average)
        assert average["fitness_ratio"] == pytest.approx(
            average["map_elites"]["mean_fitness"] / average["ga"]["mean_fitness"], rel=1e-3)
    runs, population = (report["runs"][0]["comparisons"][b]["ga"] for b in ("runs", "population"))
    assert runs["vases"] == population["vases"] == 4
    # Each baseline has its own stream: run alone, it gives the same figures.
    alone = json.loads(run("bench", "diversity", "--seeds", "1", "--generations", 3, "-k", 4,
                           "--baseline", "runs").output)

    def figures(comparison):
        return {m: {k: v for k, v in comparison[m].items() if k != "seconds"} for m in ("ga", "map_elites")}

    assert figures(alone["runs"][0]["comparisons"]["runs"]) == figures(report["runs"][0]["comparisons"]["runs"])


def test_bench_diversity_trade_off_keeps_every_pair_apart():
    res = run("bench", "diversity", "--seeds", "2", "--generations", 3, "-k", 4, "--baseline", "population")
    assert res.exit_code == 0, res.output
    report = json.loads(res.output)
    assert set(report["comparisons"]) == {"population"}
    average = report["comparisons"]["population"]
    rows = average["trade_off"]
    assert [r["threshold"] for r in rows] == [6.0, 7.0, 8.0, 9.0, 10.0, 15.0, 20.0, 25.0, 30.0]
    for row in rows:
        assert 1 <= row["vases"] <= 4
        if row["vases"] >= 2:  # every pair is at least the threshold apart, so is their mean
            assert row["mean_pairwise_difference_invariant"] >= row["threshold"]
        assert {"fitness_ratio", "pairwise_difference_ratio_invariant"} <= set(row)
        met = (row["vases"] == 4 and row["fitness_ratio"] >= 0.9
               and row["pairwise_difference_ratio_invariant"] >= 2.0)
        assert row["target_met_invariant"] == met
    assert average["target"]["met_invariant_at_thresholds"] == [r["threshold"] for r in rows if r["target_met_invariant"]]


def test_bench_diversity_command_offers_the_benchmarks_baselines():
    from vaserender.bench.diversity import BASELINES
    from vaserender.cli import bench_diversity

    assert tuple(BASELINES) == bench_diversity.BASELINES


def test_bench_diversity_refuses_an_unknown_baseline():
    res = run("bench", "diversity", "--seeds", "1", "--baseline", "islands")
    assert res.exit_code == 2
    assert "--baseline" in res.output and "islands" in res.output
    res = run("bench", "diversity", "--seeds", "1", "--descriptors", "bulge,spout")
    assert res.exit_code == 1 and "unknown descriptor 'spout'" in res.output


def test_bench_diversity_target_needs_a_full_set():
    """Ratios that meet the target do not count when a seed's selection is short of vases."""
    from vaserender.bench.diversity import average_comparisons

    def comparison(qd_vases):
        ga = {"vases": 4, "mean_fitness": 1.0, "mean_pairwise_difference": 10.0,
              "mean_pairwise_difference_invariant": 5.0, "distinct_designs": 2, "distinct_designs_invariant": 1,
              "coverage": 0.1, "evaluations": 200}
        qd = {**ga, "vases": qd_vases, "mean_fitness": 0.95, "mean_pairwise_difference": 25.0,
              "mean_pairwise_difference_invariant": 12.0, "archive_coverage": 0.9}
        row = {k: qd[k] for k in ("vases", "mean_fitness", "mean_pairwise_difference",
                                   "mean_pairwise_difference_invariant", "distinct_designs_invariant")}
        return {"ga": ga, "map_elites": qd, "trade_off": [row]}

    full = average_comparisons([comparison(4), comparison(4)], (10.0,), count=4)
    assert full["fitness_ratio"] == pytest.approx(0.95) and full["pairwise_difference_ratio_invariant"] == 2.4
    assert full["target"]["met"] and full["target"]["met_invariant"]
    assert full["target"]["met_invariant_at_thresholds"] == [10.0]
    short = average_comparisons([comparison(4), comparison(3)], (10.0,), count=4)
    assert not short["target"]["met"] and not short["target"]["met_invariant"]
    assert short["target"]["met_invariant_at_thresholds"] == []


@pytest.mark.parametrize(
    "args, message",
    [
        (("--generations", 1), "generations 1 give the GA 80 evaluations"),
        (("--seeds", "3,3"), "seeds repeat"),
        (("--sheets", "{file}/sub"), "is a file, not a folder"),
    ],
)
def test_bench_diversity_bad_input_runs_nothing(tmp_path, args, message):
    taken = tmp_path / "file"
    taken.write_text("keep me")
    args = [str(a).replace("{file}", str(taken)) for a in args]
    defaults = [] if "--seeds" in args else ["--seeds", "3"]
    res = run("bench", "diversity", "-k", 3, *defaults, *args)
    assert res.exit_code == 1 and message in res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"] and taken.read_text() == "keep me"


def test_bench_diversity_takes_other_descriptors():
    res = run("bench", "diversity", "--seeds", "1", "--generations", 5, "-k", 3, "--baseline", "population",
              "--descriptors", "widest_height,rim_to_base")
    assert res.exit_code == 0, res.output
    report = json.loads(res.output)
    assert report["map_elites"]["descriptors"] == ["widest_height", "rim_to_base"]
    default = json.loads(run("bench", "diversity", "--seeds", "1", "--generations", 5, "-k", 3,
                             "--baseline", "population").output)
    assert default["map_elites"]["descriptors"] == ["bulge", "taper"]
    ours, theirs = (r["runs"][0]["comparisons"]["population"] for r in (report, default))
    assert ours["ga"]["mean_fitness"] == theirs["ga"]["mean_fitness"]  # the same GA
    assert [ours["map_elites"][k] for k in ("archive_elites", "mean_fitness")] != [
        theirs["map_elites"][k] for k in ("archive_elites", "mean_fitness")]  # another grid


def test_bench_diversity_sheets_show_every_set(tmp_path):
    from PIL import Image

    folder = tmp_path / "sheets"
    res = run("bench", "diversity", "--seeds", "3", "--generations", 2, "-k", 3, "--sheets", folder)
    assert res.exit_code == 0, res.output
    names = sorted(p.name for p in folder.iterdir())
    assert names == json.loads(res.output)["sheets"]["files"] == [
        "seed3-population-ga.png", "seed3-population-map-elites.png", "seed3-runs-ga.png", "seed3-runs-map-elites.png"]
    for name in names:
        with Image.open(folder / name) as image:
            pixels = np.asarray(image.convert("L"))
        assert pixels.min() < 128 < pixels.max()  # silhouettes drawn on a light ground

    taken = tmp_path / "taken"
    taken.write_text("keep me")
    res = run("bench", "diversity", "--seeds", "3", "--generations", 2, "-k", 3, "--sheets", taken)
    assert res.exit_code == 2 and "--sheets" in res.output
    assert taken.read_text() == "keep me"
