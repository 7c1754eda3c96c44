"""A dataset's checksum manifest, and ``dataset verify``: files, counts, schema, formats."""

from __future__ import annotations

from pathlib import Path

from vaserender import io
from vaserender.errors import JobError
from vaserender.data.farm import SIDECAR_DIR
from vaserender.io import sha256_file
from vaserender.data.formats import Tables, chosen
from vaserender.data.job import DEFAULT_FORMATS, SPLITS
from vaserender.data.jobfile import spec_from_record

MANIFEST = "checksums.sha256"
#: The farm's bookkeeping: in the folder, not in the manifest.
BOOKKEEPING = {MANIFEST, "ledger.jsonl", "failed.jsonl", "job.log", SIDECAR_DIR}


def dataset_files(root: Path) -> list[str]:
    """Every file of the dataset proper (bookkeeping and temporary files excluded), sorted."""
    out = []
    for path in root.rglob("*"):
        rel = path.relative_to(root)
        if not path.is_file() or rel.parts[0] in BOOKKEEPING or any(p.startswith(".") for p in rel.parts):
            continue
        out.append(rel.as_posix())
    return sorted(out)


def write_manifest(root: Path) -> None:
    """``checksums.sha256``: the SHA-256 of every file of :func:`dataset_files`.

    The manifest marks a finished dataset, so every file it lists (and every folder
    holding one) is flushed to the disk before it is written.
    """
    files = dataset_files(root)
    for rel in files:
        io.fsync_file(root / rel)
    for folder in sorted({(root / rel).parent for rel in files} | {root}):
        io.fsync_dir(folder)
    lines = [f"{sha256_file(root / rel)}  {rel}\n" for rel in files]
    io.write_text(root / MANIFEST, "".join(lines))


def check_manifest(root: Path) -> list[str]:
    """Files missing, changed or unlisted against the manifest."""
    problems: list[str] = []
    listed = {}
    try:
        text = (root / MANIFEST).read_text(encoding="utf-8")
    except UnicodeDecodeError:
        return [f"{MANIFEST}: not a UTF-8 text file"]
    for number, line in enumerate(text.splitlines(), start=1):
        digest, _, rel = line.partition("  ")
        if len(digest) != 64 or not rel:
            problems.append(f"{MANIFEST}, line {number}: malformed")
            continue
        listed[rel] = digest
    for rel, digest in listed.items():
        if not (root / rel).is_file():
            problems.append(f"{rel}: listed in {MANIFEST} but missing")
        elif sha256_file(root / rel) != digest:
            problems.append(f"{rel}: checksum mismatch")
    for rel in dataset_files(root):
        if rel not in listed:
            problems.append(f"{rel}: not listed in {MANIFEST}")
    return problems


def check_images(root: Path, tables: Tables) -> list[str]:
    """Two rows per vase, in one split, and exactly the listed PNG files in each split's folder."""
    problems = []
    images = tables.images
    if len(images) != 2 * len(tables.vases):
        problems.append(f"images.parquet has {len(images)} rows, expected 2 per vase ({2 * len(tables.vases)})")
    for row in images:
        if not (root / row["file_name"]).is_file():
            problems.append(f"{row['file_name']}: in images.parquet but missing")
    for split in SPLITS:
        expected = sorted(r["file_name"].split("/", 1)[1] for r in images if r["split"] == split)
        on_disk = sorted(p.name for p in (root / split).glob("*.png")) if (root / split).is_dir() else []
        if on_disk != expected:
            problems.append(f"{split}/: {len(on_disk)} PNG files, images.parquet lists {len(expected)}")
    vase_split = {}
    for row in images:
        if vase_split.setdefault(row["vase_id"], row["split"]) != row["split"]:
            problems.append(f"vase {row['vase_id']}: orientations in different splits")
    return problems


def verify(root: Path) -> list[str]:
    """Problems found in a dataset folder (empty when it is complete and consistent)."""
    if not (root / MANIFEST).is_file():
        return [f"{root}: no {MANIFEST}; not a finished vaserender dataset"]
    problems = check_manifest(root)
    formats = DEFAULT_FORMATS
    try:
        job = io.read_json(root / "job.json")
        if not isinstance(job, dict) or "spec_hash" not in job or "spec" not in job:
            problems.append("job.json: lacks spec or spec_hash")
        else:
            formats = spec_from_record(job["spec"]).formats
    except (io.InputError, JobError) as err:
        problems.append(str(err))
    try:
        import pyarrow.parquet as pq

        tables = Tables(images=pq.read_table(root / "images.parquet").to_pylist(),
                        vases=pq.read_table(root / "vases.parquet").to_pylist())
    except Exception as err:  # noqa: BLE001 - any unreadable table is a problem to report
        return problems + [f"tables unreadable ({err})"]
    problems += check_images(root, tables)
    for f in chosen(formats):
        try:
            problems += f.check(root, tables)
        except Exception as err:  # noqa: BLE001 - a corrupt file of any format is a problem to report
            problems.append(f"{f.name} files unreadable ({_one_line(err)})")
    return problems


def _one_line(err: Exception) -> str:
    text = str(err).splitlines()[0] if str(err) else type(err).__name__
    return text if len(text) <= 300 else text[:300] + "..."
