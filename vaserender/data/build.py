"""``dataset build``: from a job spec to a verified dataset folder, resumable.

The driver checks everything it can before writing anything (the job's weights,
studio and quality, the output folder, the scheduler), expands the spec into items,
takes the folder's lock (:mod:`vaserender.data.lock`: one writer per folder),
reconciles what an earlier run left (sidecars, ledger), renders only what is missing
on the chosen executor, and compacts the result. Killing it at any point and running
it again yields the same dataset. SIGTERM and SIGHUP stop it as Ctrl-C does: the
workers are stopped and :class:`~vaserender.errors.Stopped` says how to resume.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import logging
import os
import shutil
import signal
import sys
import threading
import time
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Iterator, Mapping

from vaserender import io
from vaserender.core.measures import MEASURE_VERSION
from vaserender.errors import FarmError, InputError, JobError, Stopped
from vaserender.data.compact import compact
from vaserender.data.farm import (STALL_SECONDS, WORKER_TIMEOUT, DaskExecutor, EmbeddedExecutor, RenderSettings,
                                  append_line, check_scheduler_address, remove_item_files, run_items)
from vaserender.data.job import Item, JobSpec, make_items
from vaserender.data.jobfile import parse_spec, spec_from_record
from vaserender.data.lock import HOLDER_FILE, LOCK_FILE, describe_holder, hold_folder
from vaserender.data.sidecars import read_sidecars, valid_sidecar
from vaserender.data.sources import expand_sources

LEDGER, FAILED, LOG = "ledger.jsonl", "failed.jsonl", "job.log"


def load_spec(config: Path | None, overrides: Mapping[str, Any], *, base: Path) -> JobSpec:
    """A job from a TOML file and/or command-line values (which win), with file hashes filled in."""
    data: dict[str, Any] = {}
    where = "command line"
    if config is not None:
        where = str(config)
        if config.is_dir():
            raise JobError(f"{config}: is a directory, not a file")
        try:
            text = config.read_bytes().decode("utf-8-sig")
            data = tomllib.loads(text)
        except FileNotFoundError:
            raise JobError(f"{config}: no such file") from None
        except UnicodeDecodeError:
            raise JobError(f"{config}: not a UTF-8 text file") from None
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
            src = replace(src, path=str(path.resolve()), sha256=io.sha256_file(path))
        sources.append(src)
    check_job(spec)
    return replace(spec, sources=tuple(sources), studio_sha256=_studio_hash(spec))


def check_job(spec: JobSpec) -> None:
    """Load what the job names (studio, quality, the weights of the tables and of each
    evolved source), so a typo fails before anything is rendered or written."""
    from vaserender.render.studio import find_studio, load_quality, load_studio

    load_studio(find_studio(spec.studio))
    load_quality(spec.quality)
    io.load_weights(spec.weights)
    for i, src in enumerate(spec.sources):
        if src.kind in ("evolved", "birkhoff", "map-elites"):
            try:
                io.load_weights(src.weights)
            except InputError as err:
                raise JobError(f"sources[{i}]: {err}") from None


def _studio_hash(spec: JobSpec) -> str:
    """Hash of the studio's content and of the quality preset's render settings: a change
    to either is a new job; a re-measured figure or another preset's edit is not."""
    from vaserender.render.studio import find_studio, load_quality, load_studio

    content = {"studio": load_studio(find_studio(spec.studio)).to_dict(),
               "quality": load_quality(spec.quality).render_settings()}
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()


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
        try:
            with open(self.path, "a", encoding="utf-8") as f:
                f.write(time.strftime("%Y-%m-%dT%H:%M:%S ") + message + "\n")
        except OSError as err:
            raise io.os_error_at(err, self.path) from None


def folder_job(job_file: Path) -> JobSpec:
    """The job a dataset folder's ``job.json`` records (written by this or an older version)."""
    job = io.read_json(job_file)
    if not isinstance(job, dict) or "spec" not in job:
        raise JobError(f"{job_file}: no job spec")
    return spec_from_record(job["spec"], where=str(job_file))


def _folder_is_new(root: Path) -> bool:
    """True when ``root`` is absent or holds nothing but the lock, temporaries and an empty
    ``job.json`` (what a build killed before its first item leaves)."""
    if not root.exists():
        return True
    if not root.is_dir():
        raise JobError(f"{root} exists and is not a folder")
    for path in root.iterdir():
        if path.name in (LOCK_FILE, HOLDER_FILE) or (path.name.startswith(".") and path.name.endswith(".tmp")):
            continue
        if path.name == "job.json" and path.is_file() and path.stat().st_size == 0:
            continue
        return False
    return True


def check_folder(root: Path, spec: JobSpec) -> bool:
    """Whether ``root`` holds this job (True: resume) or is new (False); refuses anything else. Reads only."""
    if _folder_is_new(root):
        return False
    job_file = root / "job.json"
    if not job_file.is_file():
        raise JobError(f"{root} exists and is not a vaserender dataset of this job; refusing to write into it")
    try:
        theirs = folder_job(job_file).hash
    except InputError as err:  # JobError included
        theirs = f"unreadable: {err}"
    if theirs != spec.hash:
        raise JobError(
            f"{root} holds a dataset of another job (spec {theirs}, this job {spec.hash}); "
            "choose another folder or remove it"
        )
    return True


def prepare_folder(root: Path, spec: JobSpec, n_items: int, provenance: list) -> bool:
    """Check that the (locked) dataset folder is new or holds this job, and write ``job.json``
    when it is new; True when resuming.

    The folder's job is read back from its ``job.json`` and hashed by today's rule, so a
    folder written before a field with a default was added still resumes.
    """
    if check_folder(root, spec):
        return True
    root.mkdir(parents=True, exist_ok=True)
    io.write_json(root / "job.json", {
        "spec_hash": spec.hash, "spec": spec.to_dict(), "items": n_items, "sources": provenance,
        "software": _software(), "measure_version": MEASURE_VERSION,
    })
    return False


def check_writable(root: Path) -> None:
    """Raise the ``OSError`` that writing into ``root`` (or creating it) would meet, before anything is written."""
    existing = root
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise NotADirectoryError(errno.ENOTDIR, os.strerror(errno.ENOTDIR), str(existing))
    if hasattr(os, "statvfs") and os.statvfs(existing).f_flag & os.ST_RDONLY:
        raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(existing))
    if not os.access(existing, os.W_OK | os.X_OK):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(existing))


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


class _Signalled(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised in the driver like Ctrl-C's ``KeyboardInterrupt``."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


@contextlib.contextmanager
def _signals_interrupt() -> Iterator[None]:
    """While the block runs, SIGTERM and SIGHUP interrupt it as Ctrl-C does (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    stopping = []

    def handler(signum, frame):
        if not stopping:  # a second signal while stopping must not cut the clean-up short
            stopping.append(signum)
            raise _Signalled(signum)

    names = [s for s in ("SIGTERM", "SIGHUP") if hasattr(signal, s)]
    previous = {name: signal.signal(getattr(signal, name), handler) for name in names}
    try:
        yield
    finally:
        for name, old in previous.items():
            signal.signal(getattr(signal, name), old)


@contextlib.contextmanager
def _dask_logs_to(log: "_Log") -> Iterator[None]:
    """Send the ``distributed`` library's log records to ``job.log`` instead of the terminal."""
    handler = logging.FileHandler(log.path, encoding="utf-8")
    handler.setFormatter(logging.Formatter("%(asctime)s %(name)s %(levelname)s %(message)s", "%Y-%m-%dT%H:%M:%S"))
    loggers = _dask_loggers()
    saved = [(logger, logger.handlers[:], logger.propagate) for logger in loggers]
    for logger in loggers:
        logger.handlers, logger.propagate = [], True
    top = logging.getLogger("distributed")
    top.handlers, top.propagate = [handler], False
    try:
        yield
    finally:
        for logger, handlers, propagate in saved:
            logger.handlers, logger.propagate = handlers, propagate
        handler.close()


def send_dask_logs_to(path: Path) -> None:
    """For the rest of the process, write the ``distributed`` library's log records to ``path``
    (created on the first record) rather than the terminal. The command line does this for a
    Dask build: a lost scheduler is then one line, with the library's details in ``job.log``."""
    handler = _AppendHandler(path)
    handler.setFormatter(logging.Formatter("%(asctime)s %(name)s %(levelname)s %(message)s", "%Y-%m-%dT%H:%M:%S"))
    for logger in _dask_loggers():
        logger.handlers, logger.propagate = [], True
    top = logging.getLogger("distributed")
    top.handlers, top.propagate = [handler], False


def _dask_loggers() -> list[logging.Logger]:
    """``distributed`` and its child loggers (dask's configuration gives some their own handlers)."""
    import distributed  # noqa: F401 - configures its loggers on import

    names = [n for n in logging.root.manager.loggerDict if n == "distributed" or n.startswith("distributed.")]
    return [logging.getLogger(n) for n in names]


class _AppendHandler(logging.Handler):
    """Appends each record to a file, once its folder exists (records before that are dropped)."""

    def __init__(self, path: Path):
        super().__init__()
        self.path = path

    def emit(self, record: logging.LogRecord) -> None:
        if self.path.parent.is_dir():
            with open(self.path, "a", encoding="utf-8") as f:
                f.write(self.format(record) + "\n")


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
    wait: float | None = None,
    worker_timeout: float = WORKER_TIMEOUT,
    stall_seconds: float = STALL_SECONDS,
) -> BuildReport:
    """Build (or resume) the dataset of ``spec`` in ``root``.

    Nothing is written until the job, the folder and the scheduler have passed their
    checks. ``wait``: seconds to wait for another build holding the folder (None: refuse
    at once). ``worker_timeout`` and ``stall_seconds``: see :mod:`vaserender.data.farm`.
    Raises :class:`~vaserender.errors.Stopped` on Ctrl-C, SIGTERM or SIGHUP.
    """
    logs: list[_Log] = []  # the folder's log, once the folder is held
    with _signals_interrupt(), contextlib.ExitStack() as stack:
        try:
            return _build(spec, root, stack, logs, base=base, workers=workers, scheduler=scheduler,
                          retries=retries, recycle_after=recycle_after, renderer=renderer, progress=progress,
                          wait=wait, worker_timeout=worker_timeout, stall_seconds=stall_seconds)
        except KeyboardInterrupt as err:
            signum = err.signum if isinstance(err, _Signalled) else signal.SIGINT
            message = f"stopped by {signal.Signals(signum).name}; run the same command again to resume"
            for log in logs:
                log(message)
            stack.close()  # stops the workers, then releases the lock
            raise Stopped(message, signal=int(signum)) from None
        except OSError as err:
            if not logs:
                raise  # nothing written yet: the folder itself is at fault
            err = io.os_error_at(err, root)  # a full disk, a quota, a folder made read-only
            message = (f"{err.filename}: {err.strerror}; fix that, then run the same command again to resume "
                       "(the items done so far are kept)")
            with contextlib.suppress(OSError):
                logs[0](f"stopped: {message}")
            raise FarmError(message) from None


def _build(spec: JobSpec, root: Path, stack: contextlib.ExitStack, logs: list, *, base: Path, workers: int,
           scheduler: str | None, retries: int, recycle_after: int, renderer: str, progress: bool,
           wait: float | None, worker_timeout: float, stall_seconds: float) -> BuildReport:
    start = time.perf_counter()
    check_job(spec)
    if scheduler is not None:
        check_scheduler_address(scheduler)
    check_writable(root)
    check_folder(root, spec)
    cores = os.cpu_count() or 1
    settings = RenderSettings(
        studio=spec.studio, quality=spec.quality, size=spec.size, exr="exr" in spec.formats,
        aov_png="aov-png" in spec.formats, threads=0 if scheduler else max(1, cores // workers), recycle_after=recycle_after, renderer=renderer,
    )
    executor = None
    if scheduler is not None:  # reachable, with a worker, before anything is written
        executor = DaskExecutor(settings, root, address=scheduler, worker_timeout=worker_timeout)
        stack.callback(executor.close)
    expansion = expand_sources(spec, base=base)
    items = make_items(spec, expansion.ids, expansion.sources, expansion.genotypes)
    if not items:
        raise JobError("the job has no vases")

    held = stack.enter_context(hold_folder(root, wait=wait))
    stack.callback(_remove_temporaries, root)  # once the workers are stopped, while the folder is still held
    resuming = prepare_folder(root, spec, len(items), expansion.provenance)
    log = _Log(root / LOG)
    logs.append(log)
    if held.previous is not None:
        log(f"taking over the folder from a build that did not stop cleanly: {describe_holder(held.previous)}")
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

    failed: list[dict[str, Any]] = []
    render_seconds = 0.0
    if pending:
        bar = _Progress(len(items), len(done), enabled=progress)
        stack.callback(bar.close)

        def on_done(result: dict[str, Any]) -> None:
            nonlocal render_seconds
            render_seconds += result["render_seconds"]
            done[result["index"]] = {k: result[k] for k in ("index", "vase_id", "files")}
            append_line(root / LEDGER, {"index": result["index"], "vase_id": result["vase_id"], "status": "done",
                                        "attempts": result["attempts"], "render_seconds": round(result["render_seconds"], 4),
                                        "worker": result["worker"]})
            bar.advance(done=True)

        def on_failed(item: Item, error: str, attempts: int) -> None:
            remove_item_files(root, item)  # files an earlier build left for it (workers write only staging folders)
            record = {"index": item.index, "vase_id": item.vase_id, "error": error, "attempts": attempts}
            append_line(root / FAILED, record)
            append_line(root / LEDGER, {**record, "status": "failed"})
            log(f"item {item.index} ({item.vase_id}) failed after {attempts} attempts: {error}")
            bar.advance(done=False)

        def on_attempt_failed(item: Item, error: str, attempt: int) -> None:
            log(f"item {item.index} ({item.vase_id}) attempt {attempt} failed: {error}")

        stopping = stack.enter_context(contextlib.ExitStack())
        try:
            if executor is None:
                executor = EmbeddedExecutor(settings, root, workers=workers)
            else:
                stack.enter_context(_dask_logs_to(log))
                stack.callback(executor.close)  # while its log still goes to job.log
            stopping.callback(executor.terminate)  # on any way out but success, the workers are stopped
            report = run_items(pending, executor, retries=retries, on_done=on_done, on_failed=on_failed,
                               on_attempt_failed=on_attempt_failed, stall_seconds=stall_seconds)
        except FarmError as err:
            log(f"stopped: {err}")
            raise
        stopping.pop_all()
        executor.close()
        failed = report.failed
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
            self._bar = None
