"""Datasets: expanding a job's sources, compacting items into tables, the card, verification.

Layout of a dataset folder::

    job.json                  the frozen spec, its hash, software versions
    train/ validation/ test/  <vase_id>_<orientation>.png and metadata.jsonl (ImageFolder)
    images.parquet            one row per image
    vases.parquet             one row per vase
    aov/                      <vase_id>_<orientation>.exr (when the job asks for EXR)
    shards/                   WebDataset tar shards (when asked)
    README.md                 the dataset card; histograms.png, contact_sheet.png
    checksums.sha256          SHA-256 of every file above
    items/ ledger.jsonl failed.jsonl job.log    the farm's bookkeeping (not in the manifest)
"""

from __future__ import annotations

import io as _io
import json
import os
import shutil
import tarfile
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from vaserender import io
from vaserender.core.evaluate import assess
from vaserender.data.farm import SIDECAR_DIR
from vaserender.core.genotype import Genotypes
from vaserender.data.job import ORIENTATIONS, SPLITS, Expansion, Item, JobError, JobSpec, aov_path, image_path, source_seed
from vaserender.render.output import image_name
from vaserender.render.pipeline import sha256_file

MANIFEST = "checksums.sha256"
BOOKKEEPING = {MANIFEST, "ledger.jsonl", "failed.jsonl", "job.log", SIDECAR_DIR}
IMAGE_COLUMNS = (
    "file_name", "image_id", "vase_id", "orientation", "split", "source", "x", "breaks", "measures",
    "standardised", "style_score", "orientation_score", "preferred_orientation", "is_preferred_orientation",
    "studio", "quality", "size", "job_seed", "item_index", "render_seed", "weights", "software", "aov_file",
)


# ----------------------------------------------------------------- sources


def expand_sources(spec: JobSpec, *, base: Path) -> Expansion:
    """The vases of every source in order; a vase already taken by an earlier source is skipped."""
    from vaserender.search.ga import EvolutionParams, evolve
    from vaserender.core.genotype import sample

    table = io.load_standardisation()
    ids: list[str] = []
    sources: list[str] = []
    parts: list[Genotypes] = []
    provenance = []
    seen: set[str] = set()

    def take(kind: str, gids: list[str], g: Genotypes, limit: int) -> int:
        taken = 0
        keep = []
        for i, gid in enumerate(gids):
            if taken >= limit:
                break
            if gid in seen:
                continue
            seen.add(gid)
            ids.append(gid)
            sources.append(kind)
            keep.append(i)
            taken += 1
        if keep:
            parts.append(g[np.array(keep)])
        return taken

    for si, src in enumerate(spec.sources):
        seq = source_seed(spec, si)
        entry = {"index": si, "kind": src.kind}
        if src.kind == "random":
            g = sample(np.random.default_rng(seq), src.count)
            entry["taken"] = take("random", g.ids(), g, src.count)
        elif src.kind in ("evolved", "birkhoff"):
            weights = io.load_weights(src.weights)
            params = EvolutionParams(method=src.method, generations=src.generations)
            taken, runs = 0, []
            for run in range(max(10, 3 * (src.count // 20 + 1))):
                if taken >= src.count:
                    break
                rng = np.random.default_rng(np.random.SeedSequence((spec.seed, 2, si, run)))
                result = evolve(rng, params=params, weights=weights, standardisation=table)
                taken += take(src.kind, result.population.ids(), result.population, src.count - taken)
                runs.append({"run": run, "few_points": result.weights.get("few_points"),
                             "best_fitness": float(result.fitness[0])})
            if taken < src.count:
                raise JobError(f"source {si} ({src.kind}): only {taken} distinct vases after {len(runs)} runs")
            entry.update(taken=taken, runs=runs, method=src.method, weights=src.weights)
        elif src.kind == "map-elites":
            from vaserender.search.map_elites import MapElitesParams, map_elites_population

            weights = io.load_weights(src.weights)
            g, _ = map_elites_population(np.random.default_rng(seq), weights=weights, standardisation=table,
                                         params=MapElitesParams(iterations=src.generations), count=src.count)
            entry.update(taken=take("map-elites", g.ids(), g, src.count), iterations=src.generations)
            if entry["taken"] < src.count:
                raise JobError(f"source {si} (map-elites): the archive holds only {entry['taken']} mutually "
                               f"different new vases, fewer than {src.count}")
        else:  # control or file
            path = Path(src.path) if Path(src.path).is_absolute() else base / src.path
            gids, g = io.read_genotypes(path)
            limit = src.count or len(g)
            entry.update(taken=take(src.kind, gids, g, limit), path=src.path)
        provenance.append(entry)
    return Expansion(ids, sources, Genotypes.concatenate(parts), provenance)


# ----------------------------------------------------------------- tables


def image_rows(spec: JobSpec, items: list[Item], sidecars: dict[int, dict], software: dict) -> tuple[list, list]:
    """Image rows and vase rows of the done items, in item order."""
    done = [it for it in items if it.index in sidecars]
    if not done:
        return [], []
    g = Genotypes.concatenate([it.genotypes() for it in done])
    weights = io.load_weights(spec.weights)
    a = assess(g, weights=weights, standardisation=io.load_standardisation())
    inverted = assess(g.flip(), weights=weights, standardisation=io.load_standardisation())
    images, vases = [], []
    for k, it in enumerate(done):
        preferred = "upright" if a.prefers_upright[k] else "inverted"
        vase = {
            "vase_id": it.vase_id, "item_index": it.index, "source": it.source, "split": it.split,
            "x": list(it.x), "breaks": list(it.breaks),
            "measures": {n: float(v[k]) for n, v in a.raw.items()},
            "standardised": {n: float(v[k]) for n, v in a.standardised.items()},
            "style_score": float(a.style[k]), "orientation_score": float(a.orientation[k]),
            "preferred_orientation": preferred, "max_radius": float(a.max_radius[k]),
            "images": [image_path(it, o) for o in ORIENTATIONS],
        }
        vases.append(vase)
        for o, seed in zip(ORIENTATIONS, it.seeds):
            view = a if o == "upright" else inverted
            shown = it.genotypes() if o == "upright" else it.genotypes().flip()
            aov = aov_path(it, o) if spec.exr else ""
            images.append({
                "file_name": image_path(it, o), "image_id": image_name(it.vase_id, o), "vase_id": it.vase_id,
                "orientation": o, "split": it.split, "source": it.source,
                "x": shown.x[0].tolist(), "breaks": shown.breaks[0].tolist(),
                "measures": {n: float(v[k]) for n, v in view.raw.items()},
                "standardised": {n: float(v[k]) for n, v in view.standardised.items()},
                "style_score": float(view.style[k]), "orientation_score": float(view.orientation[k]),
                "preferred_orientation": preferred, "is_preferred_orientation": o == preferred,
                "studio": spec.studio, "quality": spec.quality, "size": spec.size, "job_seed": spec.seed,
                "item_index": it.index, "render_seed": seed, "weights": spec.weights,
                "software": json.dumps(software, sort_keys=True), "aov_file": aov,
            })
    return images, vases


def _write_parquet(path: Path, rows: list[dict]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.Table.from_pylist(rows), path, compression="zstd")


def _write_jsonl(path: Path, rows: list[dict]) -> None:
    with open(path, "w", encoding="utf-8") as f:
        for row in rows:
            f.write(json.dumps(io.to_jsonable(row), sort_keys=True) + "\n")


def _write_shards(folder: Path, root: Path, images: list[dict], shard_size: int) -> None:
    """WebDataset tar shards: per image ``<key>.png`` and ``<key>.json``; keys have no dots."""
    folder.mkdir()
    for number, start in enumerate(range(0, len(images), shard_size)):
        with tarfile.open(folder / f"shard-{number:06d}.tar", "w", format=tarfile.USTAR_FORMAT) as tar:
            for row in images[start : start + shard_size]:
                key = row["image_id"]
                for suffix, data in (
                    ("png", (root / row["file_name"]).read_bytes()),
                    ("json", json.dumps(io.to_jsonable(row), sort_keys=True).encode()),
                ):
                    info = tarfile.TarInfo(f"{key}.{suffix}")
                    info.size, info.mtime, info.mode = len(data), 0, 0o644
                    tar.addfile(info, _io.BytesIO(data))


def compact(root: Path, spec: JobSpec, items: list[Item], sidecars: dict[int, dict], *, failed: int) -> dict:
    """Build tables, metadata, card, plots and shards in a temporary folder, then move them in.

    Nothing is appended in place: every table is written whole and renamed over the old one.
    Returns the counts written to the card.
    """
    from vaserender.plots import dataset as plots

    job = io.read_json(root / "job.json")
    images, vases = image_rows(spec, items, sidecars, job["software"])
    tmp = Path(tempfile.mkdtemp(prefix=".compact.", dir=root))
    try:
        _write_parquet(tmp / "images.parquet", images)
        _write_parquet(tmp / "vases.parquet", vases)
        for split in SPLITS:
            rows = [{**r, "file_name": r["file_name"].split("/", 1)[1]} for r in images if r["split"] == split]
            if rows:
                (tmp / split).mkdir()
                _write_jsonl(tmp / split / "metadata.jsonl", rows)
        if spec.webdataset:
            _write_shards(tmp / "shards", root, images, spec.shard_size)
        counts = card_counts(images, vases, failed)
        plots.measure_histograms(vases, tmp / "histograms.png")
        plots.contact_sheet([root / r["file_name"] for r in images[:24]], [r["image_id"] for r in images[:24]],
                            tmp / "contact_sheet.png")
        (tmp / "README.md").write_text(card(spec, job, counts), encoding="utf-8")
        for path in sorted(tmp.rglob("*")):
            if path.is_file():
                target = root / path.relative_to(tmp)
                target.parent.mkdir(parents=True, exist_ok=True)
                os.replace(path, target)
        if not spec.webdataset and (root / "shards").exists():
            shutil.rmtree(root / "shards")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    write_manifest(root)
    return counts


def card_counts(images: list[dict], vases: list[dict], failed: int) -> dict[str, Any]:
    by = lambda rows, key: {k: sum(1 for r in rows if r[key] == k) for k in sorted({r[key] for r in rows})}  # noqa: E731
    return {"vases": len(vases), "images": len(images), "failed_items": failed,
            "per_source": by(vases, "source"), "per_split": by(vases, "split")}


def card(spec: JobSpec, job: dict, counts: dict) -> str:
    """The dataset card (README.md)."""
    table = "\n".join(f"| {k} | {v} |" for k, v in counts["per_source"].items())
    splits = "\n".join(f"| {k} | {v} | {2 * v} |" for k, v in counts["per_split"].items())
    return f"""# vaserender dataset `{job['spec_hash']}`

Studio-lit images of vases with their aesthetic measures and orientation labels, made by
vaserender {job['software'].get('vaserender', '?')} (Mitsuba {job['software'].get('mitsuba', '?')},
Dr.Jit {job['software'].get('drjit', '?')}). Every vase is shown upright and inverted, in the
`{spec.studio}` studio at `{spec.quality}` quality, {spec.size}x{spec.size} pixels.

{counts['vases']} vases, {counts['images']} images{f", {counts['failed_items']} items failed (see failed.jsonl)" if counts['failed_items'] else ""}.

| source | vases |
|---|---|
{table}

| split | vases | images |
|---|---|---|
{splits}

## Loading

```python
from datasets import load_dataset
ds = load_dataset("imagefolder", data_dir="path/to/this/folder")   # train / validation / test
import pyarrow.parquet as pq
images = pq.read_table("images.parquet").to_pandas()              # one row per image
vases = pq.read_table("vases.parquet").to_pandas()                # one row per vase
```

Each image row holds the vase id, `orientation` (`upright`/`inverted`), `source`, the genotype
as shown (`x`, `breaks`), the raw and standardised `measures` of that view, `style_score`,
`orientation_score`, `preferred_orientation` and `is_preferred_orientation`, the studio, quality,
size, job seed, item index and render seed, and the software versions. Both orientations of a
vase are always in the same split. `vaserender dataset verify` checks every file against
`checksums.sha256`.

![measures](histograms.png)

![sample images](contact_sheet.png)

## Job spec

```json
{json.dumps(spec.to_dict(), indent=2, sort_keys=True)}
```
"""


# ----------------------------------------------------------------- manifest and verification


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
    lines = [f"{sha256_file(root / rel)}  {rel}\n" for rel in dataset_files(root)]
    io.write_text(root / MANIFEST, "".join(lines))


def verify(root: Path) -> list[str]:
    """Problems found in a dataset folder (empty when it is complete and consistent)."""
    problems: list[str] = []
    if not (root / MANIFEST).is_file():
        return [f"{root}: no {MANIFEST}; not a finished vaserender dataset"]
    listed = {}
    for number, line in enumerate((root / MANIFEST).read_text(encoding="utf-8").splitlines(), start=1):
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
    try:
        import pyarrow.parquet as pq

        images = pq.read_table(root / "images.parquet").to_pylist()
        vases = pq.read_table(root / "vases.parquet").to_pylist()
    except Exception as err:  # noqa: BLE001 - any unreadable table is a problem to report
        return problems + [f"tables unreadable ({err})"]
    if images:
        missing = [c for c in IMAGE_COLUMNS if c not in images[0]]
        if missing:
            problems.append(f"images.parquet: missing columns {', '.join(missing)}")
    if len(images) != 2 * len(vases):
        problems.append(f"images.parquet has {len(images)} rows, expected 2 per vase ({2 * len(vases)})")
    for row in images:
        if not (root / row["file_name"]).is_file():
            problems.append(f"{row['file_name']}: in images.parquet but missing")
    for split in SPLITS:
        meta = root / split / "metadata.jsonl"
        expected = sorted(r["file_name"].split("/", 1)[1] for r in images if r["split"] == split)
        found = sorted(json.loads(l)["file_name"] for l in meta.read_text().splitlines()) if meta.is_file() else []
        if found != expected:
            problems.append(f"{split}/metadata.jsonl lists {len(found)} images, images.parquet {len(expected)}")
        on_disk = sorted(p.name for p in (root / split).glob("*.png")) if (root / split).is_dir() else []
        if on_disk != expected:
            problems.append(f"{split}/: {len(on_disk)} PNG files, images.parquet lists {len(expected)}")
    vase_split = {}
    for row in images:
        if vase_split.setdefault(row["vase_id"], row["split"]) != row["split"]:
            problems.append(f"vase {row['vase_id']}: orientations in different splits")
    try:
        job = io.read_json(root / "job.json")
        if "spec_hash" not in job or "spec" not in job:
            problems.append("job.json: lacks spec or spec_hash")
    except io.InputError as err:
        problems.append(str(err))
    return problems


def read_sidecars(root: Path) -> dict[int, dict]:
    out = {}
    folder = root / SIDECAR_DIR
    if folder.is_dir():
        for path in sorted(folder.glob("*.json")):
            try:
                data = json.loads(path.read_text(encoding="utf-8"))
                out[int(data["index"])] = data
            except (ValueError, KeyError, OSError):
                continue  # unreadable sidecar: the item is simply not done
    return out


def valid_sidecar(root: Path, item: Item, sidecar: dict, *, exr: bool) -> bool:
    """The sidecar belongs to this item and every file it lists exists with its checksum."""
    if sidecar.get("vase_id") != item.vase_id or sorted(sidecar.get("files", {})) != sorted(item.files(exr=exr)):
        return False
    return all((root / rel).is_file() and sha256_file(root / rel) == digest for rel, digest in sidecar["files"].items())

