"""``dataset build``: from a job spec to a verified dataset folder, resumable.

The driver expands the spec into items, reconciles what an earlier run left (sidecars,
ledger), renders only what is missing on the chosen executor, and compacts the
result. Killing it at any point and running it again yields the same dataset.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys
import time
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Mapping

from vaserender import io
from vaserender.core.measures import MEASURE_VERSION
from vaserender.errors import JobError, Interrupted
from vaserender.data.compact import compact
from vaserender.data.farm import DaskExecutor, EmbeddedExecutor, RenderSettings, append_line, run_items
from vaserender.data.job import Item, JobSpec, make_items
from vaserender.data.jobfile import parse_spec, spec_from_record
from vaserender.data.sidecars import read_sidecars, valid_sidecar
from vaserender.data.sources import expand_sources

LEDGER, FAILED, LOG = "ledger.jsonl", "failed.jsonl", "job.log"


def load_spec(config: Path | None, overrides: Mapping[str, Any], *, base: Path) -> JobSpec:
    """A job from a TOML file and/or command-line values (which win), with file hashes filled in."""
    data: dict[str, Any] = {}
    where = "command line"
    if config is not None:
        where = str(config)
        try:
            with open(config, "rb") as f:
                data = tomllib.load(f)
        except FileNotFoundError:
            raise JobError(f"{config}: no such file") from None
        except tomllib.TOMLDecodeError as err:
            raise JobError(f"{config}: not valid TOML ({err})") from None
        base = config.parent
    for key, value in overrides.items():
        if key == "sources":
            data["sources"] = list(data.get("sources", [])) + list(value)
        else:
            data[key] = value
    spec = parse_spec(data, where=where)
    sources = []
    for i, src in enumerate(spec.sources):
        if src.kind in ("control", "file"):
            path = Path(src.path) if Path(src.path).is_absolute() else base / src.path
            if not path.is_file():
                raise JobError(f"{where}: sources[{i}]: {path}: no such file")
            src = replace(src, path=str(path.resolve()), sha256=hashlib.sha256(path.read_bytes()).hexdigest())
        sources.append(src)
    from vaserender.render.studio import find_studio, load_quality, load_studio

    studio_path = find_studio(spec.studio)
    load_studio(studio_path)
    load_quality(spec.quality)
    return replace(spec, sources=tuple(sources), studio_sha256=_studio_hash(studio_path))


def _studio_hash(studio_path: Path) -> str:
    """Hash of the studio file and the quality presets: changing either is a new job."""
    from vaserender.render.studio import QUALITY_FILE, scenes_dirs

    h = hashlib.sha256(studio_path.read_bytes())
    for d in scenes_dirs():
        if (d / QUALITY_FILE).is_file():
            h.update((d / QUALITY_FILE).read_bytes())
            break
    return h.hexdigest()


@dataclass(frozen=True, kw_only=True)
class BuildReport:
    """What a build did: items in the job, rendered now, reused from an earlier run, failed."""

    root: Path
    total: int
    rendered: int
    reused: int
    failed: list[dict[str, Any]]
    wall_seconds: float
    render_seconds: float
    counts: dict[str, Any]


class _Log:
    def __init__(self, path: Path):
        self.path = path

    def __call__(self, message: str) -> None:
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(time.strftime("%Y-%m-%dT%H:%M:%S ") + message + "\n")


def folder_job(job_file: Path) -> JobSpec:
    """The job a dataset folder's ``job.json`` records (written by this or an older version)."""
    job = io.read_json(job_file)
    if not isinstance(job, dict) or "spec" not in job:
        raise JobError(f"{job_file}: no job spec")
    return spec_from_record(job["spec"], where=str(job_file))


def prepare_folder(root: Path, spec: JobSpec, n_items: int, provenance: list) -> bool:
    """Create the dataset folder or check that it holds this job; True when resuming.

    The folder's job is read back from its ``job.json`` and hashed by today's rule, so a
    folder written before a field with a default was added still resumes.
    """
    job_file = root / "job.json"
    if job_file.is_file():
        try:
            theirs = folder_job(job_file).hash
        except JobError as err:
            theirs = f"unreadable: {err}"
        if theirs != spec.hash:
            raise JobError(
                f"{root} holds a dataset of another job (spec {theirs}, this job {spec.hash}); "
                "choose another folder or remove it"
            )
        return True
    if root.exists() and (not root.is_dir() or any(root.iterdir())):
        raise JobError(f"{root} exists and is not a vaserender dataset of this job; refusing to write into it")
    root.mkdir(parents=True, exist_ok=True)
    io.write_json(job_file, {
        "spec_hash": spec.hash, "spec": spec.to_dict(), "items": n_items, "sources": provenance,
        "software": _software(), "measure_version": MEASURE_VERSION,
    })
    return False


def _software() -> dict[str, str]:
    from vaserender.render.mitsuba import check_backend

    return {**io.software_versions(), **check_backend()}


def _remove_temporaries(root: Path) -> int:
    removed = 0
    for path in list(root.rglob(".*.tmp")) + list(root.glob(".compact.*")):
        if path.is_dir():
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink(missing_ok=True)
        removed += 1
    return removed


def build(
    spec: JobSpec,
    root: Path,
    *,
    base: Path,
    workers: int = 1,
    scheduler: str | None = None,
    retries: int = 2,
    recycle_after: int = 0,
    renderer: str = "vaserender.data.farm:studio_renderer",
    progress: bool = True,
) -> BuildReport:
    """Build (or resume) the dataset of ``spec`` in ``root``."""
    start = time.perf_counter()
    expansion = expand_sources(spec, base=base)
    items = make_items(spec, expansion.ids, expansion.sources, expansion.genotypes)
    if not items:
        raise JobError("the job has no vases")
    resuming = prepare_folder(root, spec, len(items), expansion.provenance)
    log = _Log(root / LOG)
    log(f"{'resume' if resuming else 'start'} job {spec.hash}: {len(items)} items; removed "
        f"{_remove_temporaries(root)} temporary files")
    (root / FAILED).unlink(missing_ok=True)

    sidecars = read_sidecars(root)
    ledger_done = _ledger_done(root / LEDGER)
    done: dict[int, dict] = {}
    for it in items:
        sc = sidecars.get(it.index)
        if sc is not None and valid_sidecar(root, it, sc, spec):
            done[it.index] = sc
            if it.index not in ledger_done:
                append_line(root / LEDGER, {"index": it.index, "vase_id": it.vase_id, "status": "done", "recovered": True})
        elif it.index in ledger_done:
            log(f"item {it.index} ({it.vase_id}) is in the ledger but its files do not verify; rendering it again")
    pending = [it for it in items if it.index not in done]
    log(f"{len(done)} items verified, {len(pending)} to render")

    cores = os.cpu_count() or 1
    settings = RenderSettings(
        studio=spec.studio, quality=spec.quality, size=spec.size, exr="exr" in spec.formats,
        aov_png="aov-png" in spec.formats,
        threads=0 if scheduler else max(1, cores // workers), recycle_after=recycle_after, renderer=renderer,
    )
    failed: list[dict[str, Any]] = []
    render_seconds = 0.0
    if pending:
        bar = _Progress(len(items), len(done), enabled=progress)

        def on_done(result: dict[str, Any]) -> None:
            nonlocal render_seconds
            render_seconds += result["render_seconds"]
            done[result["index"]] = {k: result[k] for k in ("index", "vase_id", "files")}
            append_line(root / LEDGER, {"index": result["index"], "vase_id": result["vase_id"], "status": "done",
                                        "attempts": result["attempts"], "render_seconds": round(result["render_seconds"], 4),
                                        "worker": result["worker"]})
            bar.advance(done=True)

        def on_failed(item: Item, error: str, attempts: int) -> None:
            record = {"index": item.index, "vase_id": item.vase_id, "error": error, "attempts": attempts}
            append_line(root / FAILED, record)
            append_line(root / LEDGER, {**record, "status": "failed"})
            log(f"item {item.index} ({item.vase_id}) failed after {attempts} attempts: {error}")
            bar.advance(done=False)

        def on_attempt_failed(item: Item, error: str, attempt: int) -> None:
            log(f"item {item.index} ({item.vase_id}) attempt {attempt} failed: {error}")

        executor = DaskExecutor(settings, root, address=scheduler) if scheduler else EmbeddedExecutor(
            settings, root, workers=workers)
        try:
            report = run_items(pending, executor, retries=retries, on_done=on_done, on_failed=on_failed,
                               on_attempt_failed=on_attempt_failed)
            failed = report.failed
            executor.close()
        except KeyboardInterrupt:
            executor.terminate()
            log("interrupted; run the same command again to resume")
            raise Interrupted(f"interrupted with {len(done)} of {len(items)} items done; "
                              "run the same command again to resume") from None
        finally:
            bar.close()
    counts = compact(root, spec, items, done, failed=len(failed))
    wall = time.perf_counter() - start
    log(f"finished: {len(done)} done, {len(failed)} failed, {wall:.1f} s")
    return BuildReport(root=root, total=len(items), rendered=len(pending) - len(failed),
                       reused=len(items) - len(pending), failed=failed, wall_seconds=wall,
                       render_seconds=render_seconds, counts=counts)


def _ledger_done(path: Path) -> set[int]:
    out: set[int] = set()
    if path.is_file():
        for line in path.read_text(encoding="utf-8").splitlines():
            try:
                rec = json.loads(line)
            except ValueError:
                continue  # a line cut short by a kill
            if rec.get("status") == "done":
                out.add(int(rec["index"]))
    return out


class _Progress:
    """done / failed / total, images per second and ETA on the terminal."""

    def __init__(self, total: int, already: int, *, enabled: bool):
        self.total, self.done, self.failed = total, already, 0
        self._start, self._fresh = time.perf_counter(), 0
        self._bar = None
        if enabled and sys.stderr.isatty():
            from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

            self._bar = Progress(TextColumn("[bold]dataset"), BarColumn(), TextColumn("{task.fields[status]}"),
                                 TimeRemainingColumn(), transient=False)
            self._task = self._bar.add_task("build", total=total, completed=already, status=self._status())
            self._bar.start()

    def _status(self) -> str:
        elapsed = max(time.perf_counter() - self._start, 1e-9)
        rate = 2 * self._fresh / elapsed
        return f"{self.done} done / {self.failed} failed / {self.total}  {rate:.2f} images/s"

    def advance(self, *, done: bool) -> None:
        if done:
            self.done += 1
            self._fresh += 1
        else:
            self.failed += 1
        if self._bar is not None:
            self._bar.update(self._task, completed=self.done + self.failed, status=self._status())

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()
