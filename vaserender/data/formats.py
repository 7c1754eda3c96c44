"""Output formats of a dataset: a registry of named entries, each saying what it writes.

Every job renders its images to ``<split>/<vase_id>_<orientation>.png`` and writes the
card, plots and manifest; a format adds files around them:

- ``imagefolder``: ``<split>/metadata.jsonl``, for ``datasets.load_dataset("imagefolder")``.
- ``parquet``: ``images.parquet`` (one row per image) and ``vases.parquet`` (one per vase);
  every job has it, since verification and survey kits read these tables.
- ``webdataset``: ``shards/shard-NNNNNN.tar``, per image ``<key>.png`` and ``<key>.json``.
- ``exr``: ``aov/<vase_id>_<orientation>.exr``, linear light with AOVs, written by the
  workers with the images, and an ``aov_file`` column in the image rows.

A job names its formats in ``formats = [...]`` (:data:`vaserender.data.job.DEFAULT_FORMATS`
when it does not). To add a format, add one :class:`Format` to :data:`FORMATS` here (and a
test in ``tests/test_dataset.py``): the job files, the ``--formats`` flag, the workers'
file lists, compaction, the card and ``dataset verify`` all read this registry.
"""

from __future__ import annotations

import io as _io
import json
import tarfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable

from vaserender import io
from vaserender.data.job import ORIENTATIONS, SPLITS, Item, JobSpec, aov_path, image_path


@dataclass(frozen=True, kw_only=True)
class Tables:
    """The rows of a dataset: ``images`` (two per vase, item order) and ``vases``."""

    images: list[dict[str, Any]]
    vases: list[dict[str, Any]]


def _none(*args: Any) -> None:
    return None


def _no_files(item: Item) -> list[str]:
    return []


def _no_columns(item: Item, orientation: str) -> dict[str, Any]:
    return {}


def _no_problems(root: Path, tables: Tables) -> list[str]:
    return []


@dataclass(frozen=True, kw_only=True)
class Format:
    """One output format.

    ``writes``: the files it adds, relative to the dataset folder (for people).
    ``item_files(item)``: files a worker writes for an item, beside its two PNGs.
    ``aovs``: the workers must render AOVs for it.
    ``columns(item, orientation)``: extra columns of an image row.
    ``write(out, root, spec, tables)``: files written at compaction into the temporary
    folder ``out`` (moved into the dataset folder ``root`` afterwards).
    ``check(root, tables)``: problems ``dataset verify`` reports for it.
    ``loading``: Markdown for the card's Loading section.
    """

    name: str
    writes: str
    item_files: Callable[[Item], list[str]] = _no_files
    aovs: bool = False
    columns: Callable[[Item, str], dict[str, Any]] = _no_columns
    write: Callable[[Path, Path, JobSpec, Tables], None] = _none
    check: Callable[[Path, Tables], list[str]] = _no_problems
    loading: str = ""


def write_jsonl(path: Path, rows: list[dict]) -> None:
    with open(path, "w", encoding="utf-8") as f:
        for row in rows:
            f.write(json.dumps(io.to_jsonable(row), sort_keys=True) + "\n")


def write_parquet(path: Path, rows: list[dict]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.Table.from_pylist(rows), path, compression="zstd")


# ----------------------------------------------------------------- imagefolder


def split_rows(tables: Tables, split: str) -> list[dict]:
    """Image rows of ``split`` with ``file_name`` relative to the split's folder."""
    return [{**r, "file_name": r["file_name"].split("/", 1)[1]} for r in tables.images if r["split"] == split]


def _write_imagefolder(out: Path, root: Path, spec: JobSpec, tables: Tables) -> None:
    for split in SPLITS:
        rows = split_rows(tables, split)
        if rows:
            (out / split).mkdir()
            write_jsonl(out / split / "metadata.jsonl", rows)


def _check_imagefolder(root: Path, tables: Tables) -> list[str]:
    problems = []
    for split in SPLITS:
        meta = root / split / "metadata.jsonl"
        expected = sorted(r["file_name"] for r in split_rows(tables, split))
        found = sorted(json.loads(l)["file_name"] for l in meta.read_text().splitlines()) if meta.is_file() else []
        if found != expected:
            problems.append(f"{split}/metadata.jsonl lists {len(found)} images, images.parquet {len(expected)}")
    return problems


# ----------------------------------------------------------------- parquet

#: Columns every image row has (formats may add more).
IMAGE_COLUMNS = (
    "file_name", "image_id", "vase_id", "orientation", "split", "source", "x", "breaks", "measures",
    "standardised", "style_score", "orientation_score", "preferred_orientation", "is_preferred_orientation",
    "studio", "quality", "size", "job_seed", "item_index", "render_seed", "weights", "software",
)


def _write_parquet(out: Path, root: Path, spec: JobSpec, tables: Tables) -> None:
    write_parquet(out / "images.parquet", tables.images)
    write_parquet(out / "vases.parquet", tables.vases)


def _check_parquet(root: Path, tables: Tables) -> list[str]:
    missing = [c for c in IMAGE_COLUMNS if tables.images and c not in tables.images[0]]
    return [f"images.parquet: missing columns {', '.join(missing)}"] if missing else []


# ----------------------------------------------------------------- webdataset

SHARDS = "shards"


def _write_shards(out: Path, root: Path, spec: JobSpec, tables: Tables) -> None:
    """``spec.shard_size`` images per tar shard; keys are image ids, which have no dots."""
    (out / SHARDS).mkdir()
    images = tables.images
    for number, start in enumerate(range(0, len(images), spec.shard_size)):
        with tarfile.open(out / SHARDS / f"shard-{number:06d}.tar", "w", format=tarfile.USTAR_FORMAT) as tar:
            for row in images[start : start + spec.shard_size]:
                key = row["image_id"]
                for suffix, data in (
                    ("png", (root / row["file_name"]).read_bytes()),
                    ("json", json.dumps(io.to_jsonable(row), sort_keys=True).encode()),
                ):
                    info = tarfile.TarInfo(f"{key}.{suffix}")
                    info.size, info.mtime, info.mode = len(data), 0, 0o644
                    tar.addfile(info, _io.BytesIO(data))


def _check_shards(root: Path, tables: Tables) -> list[str]:
    names: set[str] = set()
    for path in sorted((root / SHARDS).glob("*.tar")):
        try:
            with tarfile.open(path) as tar:
                names.update(tar.getnames())
        except (tarfile.TarError, OSError) as err:
            return [f"{path.relative_to(root)}: unreadable ({err})"]
    expected = {f"{r['image_id']}.{suffix}" for r in tables.images for suffix in ("png", "json")}
    if names != expected:
        return [f"{SHARDS}/: {len(expected - names)} image files missing, {len(names - expected)} unexpected"]
    return []


# ----------------------------------------------------------------- exr


def _aov_files(item: Item) -> list[str]:
    return [aov_path(item, o) for o in ORIENTATIONS]


def _aov_column(item: Item, orientation: str) -> dict[str, Any]:
    return {"aov_file": aov_path(item, orientation)}


def _check_aovs(root: Path, tables: Tables) -> list[str]:
    return [f"{r.get('aov_file') or r['image_id'] + ' (no aov_file)'}: in images.parquet but missing"
            for r in tables.images if not r.get("aov_file") or not (root / r["aov_file"]).is_file()]


FORMATS: dict[str, Format] = {f.name: f for f in (
    Format(name="imagefolder", writes="<split>/metadata.jsonl", write=_write_imagefolder,
           check=_check_imagefolder, loading=(
               'from datasets import load_dataset\n'
               'ds = load_dataset("imagefolder", data_dir="path/to/this/folder")   # train / validation / test')),
    Format(name="parquet", writes="images.parquet, vases.parquet", write=_write_parquet, check=_check_parquet,
           loading=(
               'import pyarrow.parquet as pq\n'
               'images = pq.read_table("images.parquet").to_pandas()              # one row per image\n'
               'vases = pq.read_table("vases.parquet").to_pandas()                # one row per vase')),
    Format(name="webdataset", writes=f"{SHARDS}/shard-NNNNNN.tar", write=_write_shards, check=_check_shards,
           loading=(
               'import glob, webdataset as wds\n'
               f'ds = wds.WebDataset(sorted(glob.glob("{SHARDS}/*.tar"))).decode("pil")  # png + json per image')),
    Format(name="exr", writes="aov/<vase_id>_<orientation>.exr", item_files=_aov_files, aovs=True,
           columns=_aov_column, check=_check_aovs, loading=(
               '# aov/<image_id>.exr: linear RGB with AOVs; the aov_file column of images.parquet names it')),
)}
#: Formats every job writes: the tables are what verification and survey kits read.
REQUIRED_FORMATS = ("parquet",)


def chosen(names: Iterable[str]) -> list[Format]:
    """The formats named, in registry order (unknown names are left out)."""
    names = set(names)
    return [f for name, f in FORMATS.items() if name in names]


def item_files(item: Item, formats: Iterable[str]) -> list[str]:
    """Paths, relative to the dataset folder, that a worker writes for ``item``."""
    return [image_path(item, o) for o in ORIENTATIONS] + [p for f in chosen(formats) for p in f.item_files(item)]


def needs_aovs(formats: Iterable[str]) -> bool:
    """Whether the workers must render AOVs for these formats."""
    return any(f.aovs for f in chosen(formats))


def format_columns(item: Item, orientation: str, formats: Iterable[str]) -> dict[str, Any]:
    """The columns these formats add to an image row."""
    return {k: v for f in chosen(formats) for k, v in f.columns(item, orientation).items()}
