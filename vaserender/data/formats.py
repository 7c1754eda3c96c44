"""Output formats of a dataset: a registry of named entries, each saying what it writes.

Every job renders its images to ``<split>/<vase_id>_<orientation>.png`` and writes the
card, plots and manifest; a format adds files around them:

- ``imagefolder``: ``<split>/metadata.parquet`` (one row per image) and
  ``<split>/metadata_vases.parquet`` (one per vase), typed for ``datasets``: class labels
  as int64 with the features in the Parquet ``huggingface`` metadata, image paths in
  ``file_name`` / ``<name>_file_name`` columns. ``load_dataset("imagefolder", data_dir=...)``
  and ``load_dataset(folder)`` (through the card's configs) load the same features.
- ``parquet``: ``images.parquet`` and ``vases.parquet``, typed (class labels
  dictionary-encoded, so every reader sees their names); every job has it, since
  verification and survey kits read these tables.
- ``webdataset``: ``shards/<split>-NNNNNN.tar`` per split, the split's images in a seeded
  shuffle, per sample ``<key>.png``, ``<key>.json`` (the image's typed row) and, with
  ``aov-png``, ``<key>.mask.png`` and ``<key>.depth.png``; keys are ``<split>_<image_id>``.
- ``exr``: ``aov/<vase_id>_<orientation>.exr``, linear light with AOVs, written by the
  workers with the images, and an ``aov_file`` column in the image rows.
- ``aov-png``: ``<split>/aov/<image_id>_mask.png`` (8-bit coverage) and ``_depth.png``
  (16-bit, ``depth_scale`` model units per level), written by the workers, and
  ``mask_file_name`` / ``depth_file_name`` / ``depth_scale`` columns: image features for
  ``datasets``.

A job names its formats in ``formats = [...]`` (:data:`vaserender.data.job.DEFAULT_FORMATS`
when it does not). To add a format, add one :class:`Format` to :data:`FORMATS` here (and a
test in ``tests/test_dataset.py``): the job files, the ``--formats`` flag, the workers'
file lists, compaction, the card and ``dataset verify`` all read this registry. The
columns' types are :mod:`vaserender.data.schema`'s.
"""

from __future__ import annotations

import io as _io
import json
import re
import tarfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from vaserender.errors import JobError
from vaserender.io import os_error_at
from vaserender.data.job import SPLITS, Item, JobSpec, aov_path, image_path
from vaserender.data.schema import Column, ImagePath, Value, arrow_table, image_columns, vase_columns
from vaserender.render.images import AOV_PNG_FOLDER, DEPTH_PNG_LEVELS_PER_UNIT, aov_png_names
from vaserender.render.output import ORIENTATIONS, image_name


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


def _no_text(out: Path) -> str:
    return ""


@dataclass(frozen=True, kw_only=True)
class Format:
    """One output format.

    ``writes``: the files it adds, relative to the dataset folder (for people).
    ``item_files(item)``: files a worker writes for an item, beside its two PNGs.
    ``columns(item, orientation)``: extra columns of an image row, typed by ``schema``.
    ``write(out, root, spec, tables)``: files written at compaction into the temporary
    folder ``out`` (moved into the dataset folder ``root`` afterwards).
    ``check(root, tables)``: problems ``dataset verify`` reports for it.
    ``loading(out)``: Python for the card's Loading section; ``out`` holds what ``write`` wrote.
    """

    name: str
    writes: str
    item_files: Callable[[Item], list[str]] = _no_files
    columns: Callable[[Item, str], dict[str, Any]] = _no_columns
    schema: tuple[Column, ...] = ()
    write: Callable[[Path, Path, JobSpec, Tables], None] = _none
    check: Callable[[Path, Tables], list[str]] = _no_problems
    loading: Callable[[Path], str] = _no_text


def table_columns(spec: JobSpec, tables: Tables) -> tuple[list[Column], list[Column]]:
    """The columns of the image rows (with the formats' own) and of the vase rows."""
    software = tables.images[0]["software"] if tables.images else {}
    extra = [c for f in chosen(spec.formats) for c in f.schema]
    return image_columns(software, extra), vase_columns()


def write_parquet(path: Path, rows: list[dict], columns: list[Column], *, labels: str) -> None:
    import pyarrow.parquet as pq

    table = arrow_table(rows, columns, labels=labels)
    try:
        pq.write_table(table, path, compression="zstd")
    except OSError as err:
        raise os_error_at(err, path) from None  # a write into an open file names no file


def typed_rows(rows: list[dict], columns: list[Column]) -> list[dict]:
    """``rows`` as the tables hold them: typed (float32 measures), class labels by name."""
    return arrow_table(rows, columns, labels="dictionary").to_pylist()


# ----------------------------------------------------------------- imagefolder

#: ImageFolder metadata of a split's images and of its vases (the card's two configs).
IMAGE_METADATA, VASE_METADATA = "metadata.parquet", "metadata_vases.parquet"


def split_rows(rows: list[dict], columns: list[Column], split: str) -> list[dict]:
    """Rows of ``split`` with their image paths relative to the split's folder."""
    paths = [c.name for c in columns if isinstance(c.type, ImagePath)]
    return [{**r, **{k: r[k].split("/", 1)[1] for k in paths}} for r in rows if r["split"] == split]


def _write_imagefolder(out: Path, root: Path, spec: JobSpec, tables: Tables) -> None:
    images, vases = table_columns(spec, tables)
    for split in SPLITS:
        rows = split_rows(tables.images, images, split)
        if rows:
            (out / split).mkdir()
            write_parquet(out / split / IMAGE_METADATA, rows, images, labels="int")
            write_parquet(out / split / VASE_METADATA, split_rows(tables.vases, vases, split), vases, labels="int")


def _check_imagefolder(root: Path, tables: Tables) -> list[str]:
    import pyarrow.parquet as pq

    problems = []
    for split in SPLITS:
        for name, rows, key in ((IMAGE_METADATA, tables.images, "file_name"),
                                (VASE_METADATA, tables.vases, "upright_file_name")):
            path = root / split / name
            expected = sorted(r[key].split("/", 1)[1] for r in rows if r["split"] == split)
            found = sorted(pq.read_table(path, columns=[key]).column(key).to_pylist()) if path.is_file() else []
            if found != expected:
                problems.append(f"{split}/{name} lists {len(found)} rows, the tables {len(expected)}")
    return problems


def _imagefolder_loading(out: Path) -> str:
    return ('from datasets import load_dataset\n'
            'ds = load_dataset("path/to/this/folder")                   # train / validation / test, typed by this card\n'
            'ds = load_dataset("imagefolder", data_dir="path/to/this/folder")  # the same features, without the card\n'
            'vases = load_dataset("path/to/this/folder", "vases")       # one row per vase, its two images')


# ----------------------------------------------------------------- parquet


def _write_parquet(out: Path, root: Path, spec: JobSpec, tables: Tables) -> None:
    images, vases = table_columns(spec, tables)
    write_parquet(out / "images.parquet", tables.images, images, labels="dictionary")
    write_parquet(out / "vases.parquet", tables.vases, vases, labels="dictionary")


def _check_parquet(root: Path, tables: Tables) -> list[str]:
    expected = [c.name for c in image_columns(())]
    missing = [c for c in expected if tables.images and c not in tables.images[0]]
    return [f"images.parquet: missing columns {', '.join(missing)}"] if missing else []


def _parquet_loading(out: Path) -> str:
    return ('import pyarrow.parquet as pq\n'
            'images = pq.read_table("images.parquet").to_pandas()              # one row per image\n'
            'vases = pq.read_table("vases.parquet").to_pandas()                # one row per vase')


# ----------------------------------------------------------------- webdataset

SHARDS = "shards"
#: Size units of ``--shard-size`` / ``shard_size``, in bytes.
SIZE_UNITS = {"KB": 10**3, "MB": 10**6, "GB": 10**9, "KIB": 2**10, "MIB": 2**20, "GIB": 2**30}
#: Tar block size: each member is a header block and its data padded to whole blocks.
TAR_BLOCK = 512


def parse_shard_size(value: Any, where: str) -> tuple[int, int]:
    """``(images, bytes)`` per shard from ``1000`` / ``"1000"`` (images) or ``"64MB"`` (bytes).

    A count gives ``(count, 0)``; a size gives ``(1000, bytes)``: the job's default count,
    which a byte target, once set, overrides.
    """
    if isinstance(value, int) and not isinstance(value, bool):
        text = str(value)
    elif isinstance(value, str):
        text = value.strip()
    else:
        raise JobError(f"{where}: 'shard_size' must be a number of images or a size such as '64MB', got {value!r}")
    match = re.fullmatch(r"(\d+)\s*([A-Za-z]*)", text)
    unit = match.group(2).upper() if match else ""
    if not match or (unit and unit not in SIZE_UNITS) or int(match.group(1)) < 1:
        raise JobError(f"{where}: 'shard_size' must be a positive number of images or a size with a unit "
                       f"({', '.join(u.replace('I', 'i') for u in SIZE_UNITS)}), got {value!r}")
    number = int(match.group(1))
    return (1000, number * SIZE_UNITS[unit]) if unit else (number, 0)


def shard_name(split: str, number: int) -> str:
    return f"{SHARDS}/{split}-{number:06d}.tar"


def sample_key(row: dict) -> str:
    """A sample's WebDataset key: ``<split>_<image_id>`` (no dots, so no ambiguity with extensions)."""
    return f"{row['split']}_{row['image_id']}"


def shard_order(spec: JobSpec, split: str, n: int) -> np.ndarray:
    """The seeded order of a split's ``n`` images in its shards, from ``SeedSequence((seed, 3, split))``."""
    return np.random.default_rng(np.random.SeedSequence((spec.seed, 3, SPLITS.index(split)))).permutation(n)


def _sample_files(root: Path, row: dict, typed: dict) -> list[tuple[str, bytes]]:
    key = sample_key(row)
    files = [(f"{key}.png", (root / row["file_name"]).read_bytes()),
             (f"{key}.json", json.dumps(typed, sort_keys=True).encode())]
    for aov in ("mask", "depth"):
        if f"{aov}_file_name" in row:
            files.append((f"{key}.{aov}.png", (root / row[f"{aov}_file_name"]).read_bytes()))
    return files


def _write_shards(out: Path, root: Path, spec: JobSpec, tables: Tables) -> None:
    """Each split's images in :func:`shard_order`, cut into shards of ``spec.shard_size`` images
    or, when ``spec.shard_bytes`` is set, of members (headers and padded data) of at most
    that many bytes; a shard holds at least one sample."""
    (out / SHARDS).mkdir()
    images, _ = table_columns(spec, tables)
    for split in SPLITS:
        rows = [r for r in tables.images if r["split"] == split]
        typed = typed_rows(rows, images)
        shards: list[list[list[tuple[str, bytes]]]] = []
        size = 0
        for i in shard_order(spec, split, len(rows)):
            sample = _sample_files(root, rows[i], typed[i])
            nbytes = sum(TAR_BLOCK * (1 + -(-len(data) // TAR_BLOCK)) for _, data in sample)
            if not shards or (size + nbytes > spec.shard_bytes if spec.shard_bytes
                              else len(shards[-1]) >= spec.shard_size):
                shards.append([])
                size = 0
            shards[-1].append(sample)
            size += nbytes
        for number, samples in enumerate(shards):
            path = out / shard_name(split, number)
            try:
                with tarfile.open(path, "w", format=tarfile.USTAR_FORMAT) as tar:
                    for name, data in (f for sample in samples for f in sample):
                        info = tarfile.TarInfo(name)
                        info.size, info.mtime, info.mode = len(data), 0, 0o644
                        tar.addfile(info, _io.BytesIO(data))
            except OSError as err:
                raise os_error_at(err, path) from None


def _expected_members(rows: list[dict]) -> set[str]:
    out = set()
    for r in rows:
        key = sample_key(r)
        out |= {f"{key}.png", f"{key}.json"} | {f"{key}.{a}.png" for a in ("mask", "depth") if f"{a}_file_name" in r}
    return out


def _check_shards(root: Path, tables: Tables) -> list[str]:
    problems = []
    for split in SPLITS:
        names: set[str] = set()
        for path in sorted((root / SHARDS).glob(f"{split}-*.tar")):
            try:
                with tarfile.open(path) as tar:
                    names.update(tar.getnames())
            except (tarfile.TarError, OSError) as err:
                return [f"{path.relative_to(root)}: unreadable ({err})"]
        expected = _expected_members([r for r in tables.images if r["split"] == split])
        if names != expected:
            problems.append(f"{SHARDS}/{split}-*.tar: {len(expected - names)} files missing, "
                            f"{len(names - expected)} unexpected")
    return problems


def shard_pattern(root: Path, split: str) -> str:
    """The brace pattern of a split's shards, e.g. ``shards/train-{000000..000003}.tar``."""
    count = len(list((root / SHARDS).glob(f"{split}-*.tar")))
    return f"{SHARDS}/{split}-{{000000..{count - 1:06d}}}.tar"


def _webdataset_loading(out: Path) -> str:
    lines = ["import webdataset as wds"]
    for split in SPLITS:
        if any((out / SHARDS).glob(f"{split}-*.tar")):
            lines.append(f'{split} = wds.WebDataset("{shard_pattern(out, split)}", shardshuffle=False).decode("pil")')
    lines.append('# per sample: "png" (the image), "json" (its typed row), "__key__" = <split>_<image_id>;'
                 ' shuffled across shards')
    return "\n".join(lines)


# ----------------------------------------------------------------- exr


def _aov_files(item: Item) -> list[str]:
    return [aov_path(item, o) for o in ORIENTATIONS]


def _aov_column(item: Item, orientation: str) -> dict[str, Any]:
    return {"aov_file": aov_path(item, orientation)}


def _check_aovs(root: Path, tables: Tables) -> list[str]:
    return [f"{r.get('aov_file') or r['image_id'] + ' (no aov_file)'}: in images.parquet but missing"
            for r in tables.images if not r.get("aov_file") or not (root / r["aov_file"]).is_file()]


def _exr_loading(out: Path) -> str:
    return '# aov/<image_id>.exr: linear RGB with AOVs; the aov_file column of images.parquet names it'


# ----------------------------------------------------------------- aov-png


def aov_png_paths(item: Item, orientation: str) -> tuple[str, str]:
    """The mask and depth PNGs of an image, relative to the dataset folder."""
    folder = f"{item.split}/{AOV_PNG_FOLDER}"
    return tuple(f"{folder}/{name}" for name in aov_png_names(image_name(item.vase_id, orientation)))


def _aov_png_files(item: Item) -> list[str]:
    return [p for o in ORIENTATIONS for p in aov_png_paths(item, o)]


def _aov_png_columns(item: Item, orientation: str) -> dict[str, Any]:
    mask, depth = aov_png_paths(item, orientation)
    return {"mask_file_name": mask, "depth_file_name": depth, "depth_scale": 1.0 / DEPTH_PNG_LEVELS_PER_UNIT}


def _check_aov_pngs(root: Path, tables: Tables) -> list[str]:
    return [f"{r.get(k) or r['image_id'] + f' (no {k})'}: in images.parquet but missing"
            for r in tables.images for k in ("mask_file_name", "depth_file_name")
            if not r.get(k) or not (root / r[k]).is_file()]


def _aov_png_loading(out: Path) -> str:
    return ('# "mask" (8-bit coverage) and "depth" (16-bit) load as images beside "image";\n'
            f'# depth in model units = pixel value * depth_scale ({1.0 / DEPTH_PNG_LEVELS_PER_UNIT}), 0 off the vase')


AOV_PNG_SCHEMA = (
    Column(name="mask_file_name", type=ImagePath(), description="the object mask: 8-bit PNG, 255 * coverage"),
    Column(name="depth_file_name", type=ImagePath(),
           description="the depth: 16-bit PNG, distance along the ray / depth_scale, 0 off the vase"),
    Column(name="depth_scale", type=Value(dtype="float64"), description="model units per level of the depth PNG"),
)

FORMATS: dict[str, Format] = {f.name: f for f in (
    Format(name="imagefolder", writes=f"<split>/{IMAGE_METADATA}, <split>/{VASE_METADATA}", write=_write_imagefolder,
           check=_check_imagefolder, loading=_imagefolder_loading),
    Format(name="parquet", writes="images.parquet, vases.parquet", write=_write_parquet, check=_check_parquet,
           loading=_parquet_loading),
    Format(name="webdataset", writes=f"{SHARDS}/<split>-NNNNNN.tar", write=_write_shards, check=_check_shards,
           loading=_webdataset_loading),
    Format(name="exr", writes="aov/<vase_id>_<orientation>.exr", item_files=_aov_files, columns=_aov_column,
           schema=(Column(name="aov_file", type=Value(dtype="string"),
                          description="the linear EXR with mask, depth, normal and albedo, relative to the dataset folder"),),
           check=_check_aovs, loading=_exr_loading),
    Format(name="aov-png", writes=f"<split>/{AOV_PNG_FOLDER}/<vase_id>_<orientation>_mask.png, _depth.png",
           item_files=_aov_png_files, columns=_aov_png_columns, schema=AOV_PNG_SCHEMA, check=_check_aov_pngs,
           loading=_aov_png_loading),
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


def format_columns(item: Item, orientation: str, formats: Iterable[str]) -> dict[str, Any]:
    """The columns these formats add to an image row."""
    return {k: v for f in chosen(formats) for k, v in f.columns(item, orientation).items()}
