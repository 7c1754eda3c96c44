"""Jobs: the hash rule, reading job files and job records, and old dataset folders."""

import json
import shutil
from dataclasses import dataclass, replace
from pathlib import Path

import pytest

from vaserender.errors import JobError
from vaserender.data.build import build, folder_job, load_spec, prepare_folder
from vaserender.data.job import DEFAULT_FORMATS, JobSpec, Source, assign_splits
from vaserender.data.formats import item_files
from vaserender.data.job import make_items
from vaserender.data.jobfile import parse_spec, spec_from_record
from vaserender.data.sources import expand_sources
from vaserender.data.verify import verify

ROOT = Path(__file__).resolve().parent.parent
OLD = Path(__file__).parent / "data" / "job-v0"
#: The flags that made tests/data/job-v0/plain and .../formats (see the README there).
PLAIN = {"sources": [{"kind": "random", "count": 2}], "quality": "draft", "size": 32}
FORMATS = {"sources": [{"kind": "random", "count": 2}, {"kind": "control", "path": str(ROOT / "scenes/control.jsonl")}],
           "seed": 5, "quality": "draft", "size": 32, "exr": True, "webdataset": True}


def record(name: str) -> dict:
    return json.loads((OLD / name / "job.json").read_text())


def base_spec(**changes) -> JobSpec:
    return replace(JobSpec(sources=(Source(kind="random", count=3),)), **changes)


# ----------------------------------------------------------------- the hash rule


def test_a_field_added_later_with_its_default_keeps_the_hash():
    @dataclass(frozen=True, kw_only=True)
    class LaterJobSpec(JobSpec):
        denoise: bool = False

    spec = base_spec(seed=4, formats=("parquet", "exr"))
    later = LaterJobSpec(**{k: getattr(spec, k) for k in spec.__dataclass_fields__})
    assert later.hash == spec.hash
    assert replace(later, denoise=True).hash != spec.hash


@pytest.mark.parametrize("change", [
    {"seed": 1}, {"studio": "gallery"}, {"quality": "draft"}, {"size": 64}, {"weights": "first"},
    {"formats": ("imagefolder", "parquet", "webdataset")}, {"shard_size": 10},
    {"splits": (("train", 0.5), ("test", 0.5))}, {"studio_sha256": "ab"},
    {"sources": (Source(kind="random", count=4),)}, {"sources": (Source(kind="control", sha256="cd"),)},
])
def test_every_field_that_changes_the_output_changes_the_hash(change):
    assert base_spec(**change).hash != base_spec().hash


def test_bookkeeping_and_order_do_not_change_the_hash():
    here = base_spec(sources=(Source(kind="control", path="/a/control.jsonl", sha256="cd"),))
    moved = base_spec(sources=(Source(kind="control", path="/b/control.jsonl", sha256="cd"),))
    assert here.hash == moved.hash
    assert base_spec(formats=("exr", "parquet")).hash == base_spec(formats=("parquet", "exr")).hash
    assert base_spec(formats=("parquet", "imagefolder")).hash == base_spec().hash
    # A field set explicitly to its default is the same job as one that leaves it out.
    assert "seed" not in base_spec(seed=0).canonical() and base_spec(seed=0).hash == base_spec().hash


def test_canonical_form_is_frozen():
    spec = base_spec(seed=2, formats=("parquet", "webdataset", "imagefolder"))
    assert spec.canonical() == {"sources": [{"kind": "random", "count": 3}], "seed": 2,
                                "formats": ["imagefolder", "parquet", "webdataset"]}
    # sha256 of '{"formats":["imagefolder","parquet","webdataset"],"seed":2,"sources":[{"count":3,"kind":"random"}]}'
    assert spec.hash == "a0fff918e80ad4eb"


# ----------------------------------------------------------------- job files


def test_legacy_format_keys_map_onto_formats():
    sources = [{"kind": "random", "count": 1}]
    assert parse_spec({"sources": sources}).formats == DEFAULT_FORMATS
    assert parse_spec({"sources": sources, "exr": True, "webdataset": True}).formats == (
        "imagefolder", "parquet", "webdataset", "exr")
    assert parse_spec({"sources": sources, "webdataset": True, "formats": ["exr", "parquet"]}).formats == (
        "parquet", "webdataset", "exr")
    assert parse_spec({"sources": sources, "exr": False, "formats": ["parquet", "exr"]}).formats == ("parquet",)


@pytest.mark.parametrize("data, message", [
    ({"formats": ["parquet", "tiff"]}, "unknown format 'tiff'"),
    ({"formats": "parquet"}, "'formats' must be a list"),
    ({"formats": ["imagefolder"]}, "must include 'parquet'"),
    ({"exr": "yes"}, "'exr' must be true or false"),
])
def test_bad_formats_are_rejected_with_the_key(data, message):
    with pytest.raises(JobError, match=message):
        parse_spec({"sources": [{"kind": "random", "count": 1}], **data})


def test_a_record_reads_back_as_the_same_spec(tmp_path):
    spec = load_spec(None, {**FORMATS, "splits": {"train": 0.5, "test": 0.5}}, base=tmp_path)
    assert spec_from_record(json.loads(json.dumps(spec.to_dict()))) == spec


def test_splits_of_a_small_job_are_frozen():
    assert assign_splits(10, (("train", 0.8), ("validation", 0.1), ("test", 0.1)), 0) == [
        "train", "train", "validation", "train", "train", "test", "train", "train", "train", "train"]
    labels = assign_splits(7, (("train", 0.5), ("validation", 0.25), ("test", 0.25)), 3)
    assert sorted(labels) == sorted(["train"] * 3 + ["validation"] * 2 + ["test"] * 2)  # largest remainders


def test_items_of_a_small_known_job_are_frozen(tmp_path):
    """Vase ids (the source's seed), splits, render seeds and file names of one small job.

    Changing any of them changes what an existing job's folder holds: a resume would no
    longer match, and the same job would give another dataset.
    """
    spec = load_spec(None, {"sources": [{"kind": "random", "count": 4}], "seed": 11,
                            "formats": ["imagefolder", "parquet", "exr"]}, base=tmp_path)
    e = expand_sources(spec, base=tmp_path)
    items = make_items(spec, e.ids, e.sources, e.genotypes)
    got = [(it.index, it.vase_id, it.split, it.seeds, item_files(it, spec.formats)) for it in items]
    names = [("5c68597f4256", "train", (1926383459, 914257217)), ("0c9fb1aec757", "train", (592467769, 4228488409)),
             ("d2c4cacdb4f1", "validation", (621272063, 2241884549)), ("bfc65eefb5de", "train", (520846937, 3839253123))]
    assert got == [
        (i, vid, split, seeds, [f"{split}/{vid}_upright.png", f"{split}/{vid}_inverted.png",
                                f"aov/{vid}_upright.exr", f"aov/{vid}_inverted.exr"])
        for i, (vid, split, seeds) in enumerate(names)
    ]
    assert spec.hash == "f9410327951931a1"  # covers the catalogue studio and the preset (studio_sha256)


# ----------------------------------------------------------------- folders written by older versions


@pytest.mark.parametrize("name, flags", [("plain", PLAIN), ("formats", FORMATS)])
def test_old_job_records_are_the_same_jobs(tmp_path, name, flags):
    old = record(name)
    spec = load_spec(None, flags, base=tmp_path)
    assert spec_from_record(old["spec"]).hash == spec.hash
    assert folder_job(OLD / name / "job.json").formats == spec.formats
    root = tmp_path / "ds"
    root.mkdir()
    shutil.copy(OLD / name / "job.json", root / "job.json")
    assert prepare_folder(root, spec, old["items"], []) is True  # resumed, not refused
    with pytest.raises(JobError, match="another job"):
        prepare_folder(root, replace(spec, size=64), old["items"], [])


def test_old_folder_resumes_without_rendering_again(tmp_path):
    root = tmp_path / "ds"
    shutil.copytree(OLD / "plain", root)
    report = build(load_spec(None, PLAIN, base=tmp_path), root, base=tmp_path, progress=False)
    assert (report.rendered, report.reused, report.failed) == (0, 2, [])
    assert verify(root) == []
    assert json.loads((root / "job.json").read_text()) == record("plain")  # the folder's record is kept


def test_the_studio_hash_follows_the_pixels_not_the_measured_figures(tmp_path, monkeypatch):
    """A re-measured figure or another preset's edit keeps the job; a render setting of its
    own preset or a studio edit makes it another job."""
    shipped = (ROOT / "scenes" / "quality.toml").read_text()
    scenes = tmp_path / "scenes"
    scenes.mkdir()
    monkeypatch.setenv("VASERENDER_SCENES", str(scenes))

    def studio_hash(quality_toml: str, studio_toml: str | None = None) -> str:
        (scenes / "quality.toml").write_text(quality_toml)
        if studio_toml is not None:
            (scenes / "catalogue.toml").write_text(studio_toml)
        return load_spec(None, PLAIN, base=tmp_path).studio_sha256

    first = studio_hash(shipped)
    draft = shipped.index("[draft]")
    remeasured = shipped[:draft] + shipped[draft:].replace("psnr_measured =", "psnr_measured = 1.0 #", 1)
    assert studio_hash(remeasured) == first
    assert studio_hash(shipped.replace("[final]\n", "[final]\nrr_depth = 3\n", 1)) == first
    assert studio_hash(shipped[:draft] + shipped[draft:].replace("spp = 2", "spp = 3", 1)) != first
    catalogue = (ROOT / "scenes" / "catalogue.toml").read_text()
    assert studio_hash(shipped, catalogue.replace("exposure = 1.5", "exposure = 1.6", 1)) != first
