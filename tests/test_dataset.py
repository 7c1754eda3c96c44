"""Datasets: the labels in the tables, the output formats, verification."""

import io
import json
import tarfile

import numpy as np
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

import reference_measures as ref
from conftest import make
from vaserender.cli import main
from vaserender.core.genotype import Genotypes, sample
from vaserender.core.measures import ORIENTATION_MEASURES, STYLE_MEASURES, measures
from vaserender.core.profile import profiles
from vaserender.data import formats as formats_module
from vaserender.data.build import build, load_spec
from vaserender.data.formats import FORMATS, REQUIRED_FORMATS
from vaserender.data.job import DEFAULT_FORMATS, JobSpec, Source, make_items
from vaserender.data.tables import dataset_rows
from vaserender.data.verify import verify

DOUBLE = "farm_doubles:silhouette_renderer"
SPEC = JobSpec(sources=(Source(kind="random", count=1),))


def shard_members(root) -> list[str]:
    """Names of every member of every shard, in shard and member order."""
    out = []
    for shard in sorted((root / "shards").glob("*.tar")):
        with tarfile.open(shard) as tar:
            out += tar.getnames()
    return out


def rows_of(g: Genotypes):
    items = make_items(SPEC, g.ids(), ["file"] * len(g), g)
    return items, dataset_rows(SPEC, items, {it.index for it in items}, {})


# ----------------------------------------------------------------- labels


def test_labels_of_known_vases_are_frozen():
    # A rim that flares and mass that sits high: preferred upright; the same vase stored
    # the other way up is preferred inverted. Scores under the final weights.
    up = make([0.0, -0.5, 0.0, 1.0, 1.8])
    _, t = rows_of(Genotypes.concatenate([up, up.flip()]))
    got = [(r["orientation"], r["preferred_orientation"], r["is_preferred_orientation"],
            round(r["style_score"], 9), round(r["orientation_score"], 9)) for r in t.images]
    assert got == [
        ("upright", "upright", True, 0.245325658, 0.551805473),
        ("inverted", "upright", False, 0.245325658, -0.551805473),
        ("upright", "inverted", False, 0.242125827, -0.572503367),
        ("inverted", "inverted", True, 0.242125827, 0.572503367),
    ]
    assert t.images[1]["x"] == [1.8, 1.0, 0.0, -0.5, 0.0]  # the genotype as shown
    assert [v["preferred_orientation"] for v in t.vases] == ["upright", "inverted"]
    # The measures behind the labels agree with the literal reading of SPEC §4.
    p = profiles(up)
    oracle = ref.measures(p.radius[0].tolist(), p.height[0].tolist(), set(np.flatnonzero(p.corner[0]).tolist()),
                          p.edge_degree[0].tolist())
    for name, value in oracle.items():
        assert t.images[0]["measures"][name] == pytest.approx(value, rel=1e-9, abs=1e-9), name


def test_each_vase_is_measured_once_and_its_inverted_row_is_the_other_view():
    g = sample(np.random.default_rng(8), 40)
    items, t = rows_of(g)
    assert len(t.images) == 80 and len(t.vases) == 40
    for k in range(40):
        up, down = t.images[2 * k], t.images[2 * k + 1]
        assert (up["orientation"], down["orientation"]) == ("upright", "inverted")
        assert all(down["measures"][m] == up["measures"][m] for m in STYLE_MEASURES)
        assert all(down["measures"][m] == -up["measures"][m] for m in ORIENTATION_MEASURES)
        assert down["style_score"] == up["style_score"]
        assert up["preferred_orientation"] == down["preferred_orientation"] == t.vases[k]["preferred_orientation"]
        assert up["is_preferred_orientation"] != down["is_preferred_orientation"]
        preferred = up if up["is_preferred_orientation"] else down
        assert preferred["orientation_score"] >= min(up["orientation_score"], down["orientation_score"])
        assert preferred["orientation"] == ("upright" if up["orientation_score"] >= down["orientation_score"]
                                            else "inverted")
    # Measuring the flipped genotypes instead would give other numbers for some of these vases.
    flipped = measures(g.flip())
    rows = np.array([[t.images[2 * k + 1]["measures"][m] for m in ("balance", "birkhoff_original")]
                     for k in range(40)])
    assert not np.allclose(rows, np.stack([flipped["balance"], flipped["birkhoff_original"]], axis=1))


# ----------------------------------------------------------------- formats


def test_registry_names_its_formats_and_the_defaults():
    assert set(DEFAULT_FORMATS) <= set(FORMATS) and set(REQUIRED_FORMATS) <= set(DEFAULT_FORMATS)
    assert set(FORMATS) == {"imagefolder", "parquet", "webdataset", "exr", "aov-png"}
    for name, f in FORMATS.items():
        assert f.name == name and f.writes and f"``{name}``" in formats_module.__doc__


def build_with(tmp_path, name, formats, *, count=3, **extra):
    values = {"seed": 2, "quality": "draft", "size": 32, "sources": [{"kind": "random", "count": count}],
              "formats": formats, **extra}
    root = tmp_path / name
    build(load_spec(None, values, base=tmp_path), root, base=tmp_path, renderer=DOUBLE, progress=False)
    return root


def test_each_format_writes_what_it_says_and_verify_follows_the_formats(tmp_path):
    every = build_with(tmp_path, "every", ["imagefolder", "parquet", "webdataset", "exr"])
    images = pq.read_table(every / "images.parquet").to_pylist()
    assert len(images) == 6 and len(pq.read_table(every / "vases.parquet")) == 3
    listed = sorted(n for s in ("train", "validation", "test") if (every / s / "metadata.parquet").is_file()
                    for n in pq.read_table(every / s / "metadata.parquet").column("file_name").to_pylist())
    assert listed == sorted(r["file_name"].split("/", 1)[1] for r in images)
    assert sorted(shard_members(every)) == sorted(f"{r['split']}_{r['image_id']}.{s}" for r in images
                                                  for s in ("png", "json"))
    assert sorted(p.relative_to(every).as_posix() for p in (every / "aov").glob("*.exr")) == sorted(
        r["aov_file"] for r in images)
    assert verify(every) == []
    assert "webdataset" in (every / "README.md").read_text()

    tables_only = build_with(tmp_path, "tables", ["parquet"])
    assert not list(tables_only.rglob("metadata*.parquet")) and not (tables_only / "shards").exists()
    assert not (tables_only / "aov").exists()
    assert "aov_file" not in pq.read_table(tables_only / "images.parquet").column_names
    assert verify(tables_only) == []


def test_verify_reports_what_a_format_lacks(tmp_path):
    root = build_with(tmp_path, "ds", ["imagefolder", "parquet", "webdataset", "exr"])
    aov = sorted((root / "aov").glob("*.exr"))[0]
    aov.unlink()
    shard = sorted((root / "shards").glob("*.tar"))[0]
    with tarfile.open(shard) as tar:
        kept = [(m, tar.extractfile(m).read()) for m in tar.getmembers()[2:]]
    with tarfile.open(shard, "w", format=tarfile.USTAR_FORMAT) as tar:
        for member, data in kept:
            tar.addfile(member, io.BytesIO(data))
    meta = next(root.rglob("metadata.parquet"))
    pq.write_table(pq.read_table(meta).slice(0, 0), meta)
    problems = verify(root)
    assert f"aov/{aov.name}: in images.parquet but missing" in problems
    split = shard.name.split("-")[0]
    assert any(p.startswith(f"shards/{split}-*.tar: 2 files missing") for p in problems)
    assert any(p.startswith(f"{meta.parent.name}/metadata.parquet lists 0 rows") for p in problems)


def test_cli_formats_flag_and_the_old_boolean_flags(tmp_path):
    out = tmp_path / "ds"
    result = CliRunner().invoke(main, ["dataset", "build", "--random", "2", "--quality", "draft", "--size", "32",
                                       "--formats", "parquet", "--webdataset", "--quiet", "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert json.loads((out / "job.json").read_text())["spec"]["formats"] == ["parquet", "webdataset"]
    assert (out / "shards" / "train-000000.tar").is_file() and not list(out.rglob("metadata*.parquet"))
    assert verify(out) == []
