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
from vaserender.core.measures import (MEASURE_NAMES, MEASURE_VERSION, ORIENTATION_MEASURES, STYLE_MEASURES, measures,
                                      profile_measures)
from vaserender.core.profile import Profiles, profiles
from vaserender.core.scores import PRESETS
from vaserender.errors import JobError
from vaserender.data import formats as formats_module
from vaserender.data.build import build, load_spec
from vaserender.data.formats import FORMATS, REQUIRED_FORMATS, parse_shard_size, shard_order
from vaserender.data.job import DEFAULT_FORMATS, JobSpec, Source, make_items
from vaserender.data.tables import dataset_rows
from vaserender.data.verify import verify

DOUBLE = "farm_doubles:silhouette_renderer"
SPEC = JobSpec(sources=(Source(kind="random", count=1),))
FINAL = PRESETS["final"]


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
        assert preferred["orientation_score"] == max(up["orientation_score"], down["orientation_score"])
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


# ----------------------------------------------------------------- typed tables


def test_tables_are_typed_and_describe_their_columns(tmp_path):
    import pyarrow as pa

    root = build_with(tmp_path, "ds", ["imagefolder", "parquet"])
    table = pq.read_table(root / "images.parquet")
    schema = table.schema
    for name in ("orientation", "preferred_orientation"):
        assert pa.types.is_dictionary(schema.field(name).type)
        assert table.column(name).combine_chunks().dictionary.to_pylist() == ["upright", "inverted"]
    assert schema.field("measures").type == pa.struct([pa.field(n, pa.float32()) for n in (*MEASURE_NAMES, "n_points")])
    assert schema.field("weights").type == pa.struct([pa.field(n, pa.float64()) for n in MEASURE_NAMES])
    assert pa.types.is_struct(schema.field("software").type) and schema.field("radius").type == pa.list_(pa.float64(), 50)
    assert all(f.metadata and f.metadata[b"description"] for f in schema)
    rows = table.to_pylist()
    assert {r["orientation"] for r in rows} == {"upright", "inverted"}  # every reader sees the names
    assert all(r["measure_version"] == MEASURE_VERSION for r in rows)
    assert rows[0]["weights"] == {n: FINAL.get(n) for n in MEASURE_NAMES} and "numpy" in rows[0]["software"]
    # The ImageFolder metadata holds the same rows with int labels and the Hugging Face features.
    meta = pq.read_table(root / "train" / "metadata.parquet")
    assert meta.schema.field("orientation").type == pa.int64()
    features = json.loads(meta.schema.metadata[b"huggingface"])["info"]["features"]
    assert features["orientation"] == {"names": ["upright", "inverted"], "_type": "ClassLabel"}
    by_id = {r["image_id"]: r for r in rows}
    for r in meta.to_pylist():
        assert ["upright", "inverted"][r["orientation"]] == by_id[r["image_id"]]["orientation"]
        assert r["measures"] == by_id[r["image_id"]]["measures"]


def test_profile_columns_reproduce_the_measures_through_the_core(tmp_path):
    root = build_with(tmp_path, "ds", ["parquet"], count=12)
    rows = pq.read_table(root / "images.parquet").to_pylist()
    for up, down in zip(rows[::2], rows[1::2]):
        assert (up["orientation"], down["orientation"]) == ("upright", "inverted")
        shape = profiles(Genotypes(x=np.array([up["x"]]), breaks=np.array([up["breaks"]])))
        p = Profiles(radius=np.array([up["radius"]]), height=np.array([up["height"]]), corner=np.array([up["corner"]]),
                     edge_degree=shape.edge_degree, subdivisions=1)
        got = profile_measures(p)
        for name, value in up["measures"].items():
            assert got[name][0] == pytest.approx(value, rel=1e-6, abs=1e-6), name
        # The inverted image shows the flipped profile, in model units (height 5).
        assert down["radius"] == up["radius"][::-1]
        assert np.allclose(down["height"], 5.0 - np.array(up["height"][::-1]))
        assert down["corner"] == up["corner"][::-1]


def test_card_front_matter_parses_and_matches_the_tables(tmp_path):
    import yaml

    root = build_with(tmp_path, "ds", ["imagefolder", "parquet", "exr"], count=10)
    text = (root / "README.md").read_text()
    assert text.startswith("---\n")
    meta = yaml.safe_load(text.split("---\n")[1])
    assert meta["license"] and "Reed" in text and "Improving Aesthetic Measures for Evolutionary Vase Design" in text
    images = pq.read_table(root / "images.parquet").to_pylist()
    vases = pq.read_table(root / "vases.parquet").to_pylist()
    splits = [s for s in ("train", "validation", "test") if any(v["split"] == s for v in vases)]
    configs = {c["config_name"]: c for c in meta["configs"]}
    assert [d["split"] for d in configs["default"]["data_files"]] == splits
    assert configs["vases"]["metadata_filenames"] == ["metadata_vases.parquet"]
    info = {i["config_name"]: i for i in meta["dataset_info"]}
    for name, rows in (("default", images), ("vases", vases)):
        assert {s["name"]: s["num_examples"] for s in info[name]["splits"]} == {
            s: sum(r["split"] == s for r in rows) for s in splits}
    columns = pq.read_table(root / splits[0] / "metadata.parquet").column_names
    assert [f["name"] for f in info["default"]["features"]] == ["image" if c == "file_name" else c for c in columns]
    features = {f["name"]: f for f in info["default"]["features"]}
    assert features["orientation"]["dtype"] == {"class_label": {"names": {"0": "upright", "1": "inverted"}}}
    assert {f["name"]: f["dtype"] for f in features["measures"]["struct"]} == {
        n: "float32" for n in (*MEASURE_NAMES, "n_points")}
    assert features["radius"] == {"name": "radius", "list": "float64", "length": 50}
    vase_features = [f["name"] for f in info["vases"]["features"]]
    assert vase_features[-2:] == ["upright", "inverted"] and "preferred_orientation" in vase_features


# ----------------------------------------------------------------- webdataset


def test_shard_size_in_images_or_bytes():
    assert parse_shard_size(500, "job") == (500, 0) and parse_shard_size("500", "job") == (500, 0)
    assert parse_shard_size("64MB", "job") == (1000, 64_000_000)
    assert parse_shard_size("2 MiB", "job") == (1000, 2 * 2**20)
    for bad in (0, "0", "64XB", "MB", 1.5, True, "-3"):
        with pytest.raises(JobError, match="shard_size"):
            parse_shard_size(bad, "job")


def test_shards_per_split_cut_by_count_or_size_in_a_seeded_order(tmp_path):
    by_count = build_with(tmp_path, "count", ["parquet", "webdataset"], count=10, shard_size=3)
    rows = pq.read_table(by_count / "images.parquet").to_pylist()
    spec = load_spec(None, {"seed": 2, "sources": [{"kind": "random", "count": 10}]}, base=tmp_path)
    for split in ("train", "validation", "test"):
        mine = [r for r in rows if r["split"] == split]
        shards = sorted((by_count / "shards").glob(f"{split}-*.tar"))
        assert [s.name for s in shards] == [f"{split}-{i:06d}.tar" for i in range(-(-len(mine) // 3))]
        keys = []
        for shard in shards:
            with tarfile.open(shard) as tar:
                names = tar.getnames()
            assert len(names) <= 6 and all("." not in n.rsplit(".", 1)[0] for n in names)
            keys += [n[: -len(".png")] for n in names if n.endswith(".png")]
        # The split's images in the seeded order, the same for every build of the job.
        assert keys == [f"{split}_{mine[i]['image_id']}" for i in shard_order(spec, split, len(mine))]
    train = [r for r in rows if r["split"] == "train"]
    assert list(shard_order(spec, "train", len(train))) != list(range(len(train)))

    by_size = build_with(tmp_path, "size", ["parquet", "webdataset"], count=10, shard_size="12KB")
    for shard in sorted((by_size / "shards").glob("*.tar")):
        with tarfile.open(shard) as tar:
            members = tar.getmembers()
        used = sum(512 * (1 + -(-m.size // 512)) for m in members)
        assert used <= 12_000 or len(members) == 2
    assert len(list((by_size / "shards").glob("train-*.tar"))) > 1
    assert json.loads((by_size / "job.json").read_text())["spec"]["shard_bytes"] == 12_000


def test_webdataset_iterates_each_split_with_the_tables_records(tmp_path):
    import webdataset as wds

    root = build_with(tmp_path, "ds", ["parquet", "webdataset"], count=10, shard_size=4)
    rows = {r["image_id"]: r for r in pq.read_table(root / "images.parquet").to_pylist()}
    for split in ("train", "validation", "test"):
        count = len(list((root / "shards").glob(f"{split}-*.tar")))
        if not any(r["split"] == split for r in rows.values()):
            assert count == 0, split
            continue
        assert count, split
        pattern = str(root / "shards" / f"{split}-{{000000..{count - 1:06d}}}.tar")
        seen = []
        for shard_sample in wds.WebDataset(pattern, shardshuffle=False).decode("pil"):
            record = shard_sample["json"]
            assert shard_sample["__key__"] == f"{split}_{record['image_id']}" and record["split"] == split
            assert record == rows[record["image_id"]]  # the same typed record as images.parquet
            assert shard_sample["png"].size == (32, 32)
            seen.append(record["image_id"])
        assert sorted(seen) == sorted(i for i, r in rows.items() if r["split"] == split)
