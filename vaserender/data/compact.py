"""Compaction: the finished dataset folder from the items on disk, written whole, never appended.

Layout of a dataset folder::

    job.json                  the frozen spec, its hash, software versions
    train/ validation/ test/  <vase_id>_<orientation>.png (every job),
                              metadata.parquet, metadata_vases.parquet (imagefolder),
                              aov/<vase_id>_<orientation>_mask.png, _depth.png (aov-png)
    images.parquet            one row per image (parquet)
    vases.parquet             one row per vase (parquet)
    aov/                      <vase_id>_<orientation>.exr (exr)
    shards/                   WebDataset tar shards per split (webdataset)
    README.md                 the dataset card with its YAML front matter; histograms.png, contact_sheet.png
    checksums.sha256          SHA-256 of every file above
    items/ ledger.jsonl failed.jsonl job.log    the farm's bookkeeping (not in the manifest)

The formats in brackets are entries of :mod:`vaserender.data.formats`.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import Any, Container

from vaserender import io
from vaserender.data.card import card, card_counts
from vaserender.data.formats import chosen
from vaserender.data.job import Item, JobSpec
from vaserender.data.tables import dataset_rows
from vaserender.data.verify import write_manifest
from vaserender.plots import dataset as plots


def compact(root: Path, spec: JobSpec, items: list[Item], done: Container[int], *, failed: int) -> dict[str, Any]:
    """Write the tables, each format's files, the card and plots into a temporary folder, then move them in.

    ``done``: indices of the items whose files are on disk. Every file is written whole
    and renamed over the old one; the manifest is written last. Returns the card's counts.
    """
    job = io.read_json(root / "job.json")
    tables = dataset_rows(spec, items, done, job["software"])
    tmp = Path(tempfile.mkdtemp(prefix=".compact.", dir=root))
    try:
        for f in chosen(spec.formats):
            f.write(tmp, root, spec, tables)
        counts = card_counts(tables, failed)
        shown = tables.images[:24]
        plots.measure_histograms(tables.vases, tmp / "histograms.png")
        plots.contact_sheet([root / r["file_name"] for r in shown], [r["image_id"] for r in shown],
                            tmp / "contact_sheet.png")
        (tmp / "README.md").write_text(card(spec, job, counts, tables, root=root, out=tmp), encoding="utf-8")
        for path in sorted(tmp.rglob("*")):
            if path.is_file():
                target = root / path.relative_to(tmp)
                target.parent.mkdir(parents=True, exist_ok=True)
                os.replace(path, target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    write_manifest(root)
    return counts
