"""The render farm: workers that render items, and the driver loop that feeds them.

Each worker process keeps one long-lived renderer (one scene per studio and quality)
and writes an item's images into a hidden staging folder; the driver moves them into
place and writes the item's sidecar (its files' checksums) last: a sidecar marks the
item done. Only the driver, which holds the folder's lock, writes the folder's own
names (images, sidecars, the ledger), so a Dask task still running after its driver
was stopped cannot write into a folder that is no longer its build's. Executors: embedded worker processes (the default, no
servers) or a Dask distributed cluster (``tcp://host:port``).

Faults end the build with a :class:`~vaserender.errors.FarmError` (one line, with how to
resume) rather than a hang: a worker that cannot build its renderer, a pool whose
fresh workers die before they are ready, a Dask cluster left without workers for
``worker_timeout`` seconds, a lost scheduler, or no item finishing for ``stall_seconds``.
"""

from __future__ import annotations

import ctypes
import importlib
import json
import os
import re
import shutil
import signal
import sys
import tempfile
import threading
import time
import traceback
from collections import deque
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Protocol

from vaserender.errors import FarmError, SetupError, WorkerStartError
from vaserender.io import FOLDER_ERRNOS, fsync_dir, inside, os_error_at, relocated_error, write_json
from vaserender.data.formats import item_files
from vaserender.data.job import Item
from vaserender.render.pipeline import RenderFunction, Vase, render_to_files, renderer_function

SIDECAR_DIR = "items"
#: Folder of the EXRs in a dataset (the PNGs go in their split's folder).
AOV_DIR = "aov"
#: How often (seconds) the driver looks at its workers while it waits for items.
POLL_SECONDS = 2.0
#: Default seconds a Dask cluster may be without workers (at the start, or after losing them all).
WORKER_TIMEOUT = 60.0
#: Default seconds with no item finished before the build gives up (0: never).
STALL_SECONDS = 3600.0


@dataclass(frozen=True, kw_only=True)
class RenderSettings:
    """What a worker needs to build its renderer; the same for every item of a job.

    ``renderer`` is the import path of a factory ``f(settings) ->``
    :class:`~vaserender.render.pipeline.RenderFunction` (default: the Mitsuba studio renderer).
    """

    studio: str
    quality: str
    size: int
    exr: bool = False
    aov_png: bool = False  # mask and depth PNGs beside each image
    threads: int = 0  # 0: all cores of the worker's machine
    recycle_after: int = 0  # rebuild the renderer after this many items (0: never)
    renderer: str = "vaserender.data.farm:studio_renderer"


def studio_renderer(settings: RenderSettings) -> RenderFunction:
    """The real renderer: a long-lived :class:`vaserender.render.mitsuba.Renderer`."""
    from vaserender.render.mitsuba import Renderer
    from vaserender.render.studio import load_quality, load_studio

    return renderer_function(Renderer(
        load_studio(settings.studio), load_quality(settings.quality), size=settings.size,
        threads=settings.threads or None,
    ))


def sidecar_path(root: Path, index: int) -> Path:
    return root / SIDECAR_DIR / f"{index:07d}.json"


class Worker:
    """A worker's state: its renderer, built on first use and rebuilt every ``recycle_after`` items."""

    def __init__(self, settings: RenderSettings):
        self.settings = settings
        self._render = None
        self._items = 0

    def _renderer(self) -> RenderFunction:
        if self._render is None or (self.settings.recycle_after and self._items >= self.settings.recycle_after):
            self._render = None  # free the old scene before building the new one
            try:
                module, attr = self.settings.renderer.split(":")
                self._render = getattr(importlib.import_module(module), attr)(self.settings)
            except Exception as err:  # noqa: BLE001 - any failure here fails every item alike
                cause = "".join(traceback.format_exception_only(type(err), err)).strip()
                raise WorkerStartError(f"a worker cannot build its renderer ({self.settings.renderer}): "
                                       f"{cause}") from None
            self._items = 0
        return self._render

    def ready(self) -> int:
        """Build the renderer now (so a worker that cannot start says so at once); returns the pid."""
        self._renderer()
        return os.getpid()

    def run(self, item: Item, root: str) -> dict[str, Any]:
        """Render both orientations of ``item`` into a staging folder of ``root``; returns its
        name, the files' checksums and timings.

        The images go through :func:`~vaserender.render.pipeline.render_to_files` (the
        upright image is written while the inverted one renders) into a hidden folder
        ``.item-<index>.*.tmp``; only the driver, which holds the dataset folder, moves
        them into place (:func:`commit_item`). So a task that outlives its driver (a Dask
        worker cannot stop a running task) writes nothing a later build would take for its
        own, and the next build removes what it left. An image that fails fails the item.
        """
        base = Path(root)
        wanted = [name for name, on in (("exr", self.settings.exr), ("aov-png", self.settings.aov_png)) if on]
        expected = item_files(item, wanted)
        for rel in expected:
            inside(base, rel)  # names are data: no item writes outside the dataset folder
        render = self._renderer()
        vase = Vase(index=item.index, vase_id=item.vase_id, genotype=item.genotypes(), seeds=item.seeds,
                    folder=item.split)
        stage = Path(tempfile.mkdtemp(prefix=f".item-{item.index:07d}.", suffix=".tmp", dir=base))
        try:
            start = time.perf_counter()
            outcomes = list(render_to_files(render, [vase], stage, exr=self.settings.exr, exr_folder=AOV_DIR,
                                            aov_png=self.settings.aov_png))
            seconds = time.perf_counter() - start
            files = {f.path: f.sha256 for outcome in outcomes for f in outcome.files}
            errors = [outcome.error for outcome in outcomes if outcome.error is not None]
            if errors:
                raise relocated_error(errors[0], stage, base) if isinstance(errors[0], OSError) else errors[0]
            if sorted(files) != sorted(expected):
                raise RuntimeError(f"item {item.index} wrote {sorted(files)}, not the job's {sorted(expected)}")
        except BaseException:
            shutil.rmtree(stage, ignore_errors=True)  # a failed item leaves nothing behind
            raise
        self._items += 1
        return {"index": item.index, "vase_id": item.vase_id, "files": files, "stage": stage.name,
                "render_seconds": seconds, "worker": os.getpid()}


def commit_item(root: Path, result: dict[str, Any]) -> dict[str, Any]:
    """Move a finished item's staged files into ``root`` and write its sidecar (which marks
    it done); returns the sidecar. Only the build that holds ``root`` calls this."""
    stage = inside(root, result["stage"])
    folders = set()
    for rel in result["files"]:
        target = inside(root, rel)
        target.parent.mkdir(parents=True, exist_ok=True)
        os.replace(stage / rel, target)
        folders.add(target.parent)
    for folder in sorted(folders):
        fsync_dir(folder)
    shutil.rmtree(stage, ignore_errors=True)
    sidecar = {"index": result["index"], "vase_id": result["vase_id"], "files": result["files"]}
    write_json(sidecar_path(root, result["index"]), sidecar)
    return sidecar


def remove_item_files(root: Path, item: Item) -> None:
    """Delete whatever a worker may have written for ``item`` (its images, EXRs, sidecar)."""
    for rel in item_files(item, ("exr", "aov-png")):
        inside(root, rel).unlink(missing_ok=True)
    sidecar_path(root, item.index).unlink(missing_ok=True)


# ----------------------------------------------------------------- executors


class Executor(Protocol):
    capacity: int
    root: str  # the dataset folder, as the workers see it

    def submit(self, item: Item) -> Any: ...
    def wait_any(self, handles: Iterable[Any], timeout: float) -> set[Any]: ...
    def result(self, handle: Any) -> dict[str, Any]: ...
    def check(self) -> None: ...
    def restart(self) -> None: ...
    def close(self) -> None: ...
    def terminate(self) -> None: ...


_process_worker: Worker | None = None  # one per worker process, set by the pool initializer


#: Linux's prctl option that sends the calling process a signal when its parent dies.
PR_SET_PDEATHSIG = 1


def die_with_parent(parent: int, *, poll_seconds: float = 1.0) -> None:
    """End this process with SIGTERM once its parent (pid ``parent``) is gone, SIGKILL included.

    On Linux the kernel sends the signal (``prctl(PR_SET_PDEATHSIG)``; it fires when the
    parent's *thread* that started this process ends, and the pool's workers are started
    by the thread that runs the build). Elsewhere a daemon thread looks at ``os.getppid()``
    every ``poll_seconds``.
    """
    armed = False
    if sys.platform.startswith("linux"):
        try:
            armed = ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) == 0
        except (OSError, AttributeError):
            armed = False
    if os.getppid() != parent:  # the parent died before the signal was armed
        os.kill(os.getpid(), signal.SIGTERM)
    if armed:
        return

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(poll_seconds)
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=watch, name="vaserender-parent-watch", daemon=True).start()


def _init_process(settings: RenderSettings, driver: int) -> None:
    global _process_worker
    die_with_parent(driver)
    _process_worker = Worker(settings)


def _process_task(item: Item, root: str) -> dict[str, Any]:
    return _process_worker.run(item, root)


def _process_ready() -> int:
    return _process_worker.ready()


class EmbeddedExecutor:
    """Worker processes on this machine (spawned, so no renderer state is forked).

    A fresh pool is asked to build its renderer before it gets items: a worker that
    cannot start is a :class:`~vaserender.errors.FarmError`, not a failed item.
    """

    def __init__(self, settings: RenderSettings, root: Path, *, workers: int = 1):
        import multiprocessing

        self.settings, self.root, self.workers = settings, str(root), workers
        self.capacity = 2 * workers  # one queued item per worker hides the hand-over
        self._context = multiprocessing.get_context("spawn")
        self._pool = self._start()

    def _start(self) -> ProcessPoolExecutor:
        try:
            pool = ProcessPoolExecutor(
                max_workers=self.workers, mp_context=self._context, initializer=_init_process,
                initargs=(self.settings, os.getpid()),
            )
            ready = pool.submit(_process_ready)
            ready.result()
        except BrokenProcessPool:
            raise FarmError("a worker process died while starting (out of memory, or a broken "
                            "installation?); nothing was rendered by it") from None
        except WorkerStartError as err:
            raise FarmError(str(err)) from None
        except OSError as err:
            raise FarmError(f"cannot start a worker process: {err.strerror or err}") from None
        return pool

    def submit(self, item: Item):
        return self._pool.submit(_process_task, item, self.root)

    def wait_any(self, handles, timeout: float):
        done, _ = wait(list(handles), timeout=timeout, return_when=FIRST_COMPLETED)
        return set(done)

    def result(self, handle):
        return handle.result()

    def check(self) -> None:
        pass  # a lost worker process breaks the pool, which run_items restarts

    def restart(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._pool = self._start()

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)

    def terminate(self) -> None:
        """Stop every worker process now and wait until each is gone."""
        processes = list((getattr(self._pool, "_processes", None) or {}).values())
        for process in processes:
            process.terminate()
        for process in processes:
            process.join(timeout=10)
            if process.is_alive():
                process.kill()
                process.join(timeout=10)
        self._pool.shutdown(wait=False, cancel_futures=True)


def _dask_task(item: Item, root: str, settings: RenderSettings) -> dict[str, Any]:
    from distributed import get_worker

    worker = get_worker()
    state = getattr(worker, "_vaserender_worker", None)
    if state is None or state.settings != settings:
        state = Worker(settings)
        worker._vaserender_worker = state  # one renderer per Dask worker, kept between tasks
    return state.run(item, root)


#: A Dask scheduler address: ``tcp://host:port`` (or tls://, inproc://, ucx://); host a name, IPv4 or [IPv6].
SCHEDULER_ADDRESS = re.compile(r"(tcp|tls|ucx|inproc)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+)(:[0-9]{1,5})?(/[\w.-]*)?")


def check_scheduler_address(address: str) -> str:
    """``address`` itself when it reads as a scheduler address; raises :class:`SetupError` otherwise."""
    if not SCHEDULER_ADDRESS.fullmatch(address):
        raise SetupError(f"--scheduler {address!r} is not a Dask scheduler address; give one like tcp://10.0.0.5:8786")
    return address


class DaskExecutor:
    """Items as tasks on a Dask distributed cluster; workers must see the dataset folder.

    Connecting waits up to ``worker_timeout`` seconds for a first worker; later, a
    cluster without workers for that long, or a lost scheduler, is a
    :class:`~vaserender.errors.FarmError` that says how to resume.
    """

    def __init__(self, settings: RenderSettings, root: Path, *, address: str,
                 worker_timeout: float = WORKER_TIMEOUT):
        from distributed import Client

        self.settings, self.root, self.address = settings, str(Path(root).resolve()), check_scheduler_address(address)
        self.worker_timeout = worker_timeout
        try:
            self._client = Client(address, timeout=f"{max(1.0, min(worker_timeout, 20.0))}s")
        except (OSError, ValueError) as err:
            raise SetupError(f"cannot reach the Dask scheduler at {address} ({err})") from None
        try:
            self._client.wait_for_workers(1, timeout=worker_timeout)
        except (TimeoutError, OSError) as err:
            self._client.close()
            raise SetupError(f"no Dask worker joined the scheduler at {address} within {worker_timeout:g} s "
                             f"({type(err).__name__}); start workers with `dask worker {address}`") from None
        self.capacity = max(1, 2 * self._workers())
        self._no_workers_since: float | None = None

    def _workers(self) -> int:
        try:
            return len(self._client.nthreads())
        except Exception as err:  # noqa: BLE001 - distributed raises several types for a lost scheduler
            raise self._lost(err) from None

    def _lost(self, err: BaseException) -> FarmError:
        cause = (str(err).splitlines() or [""])[0].rstrip(":")
        return FarmError(f"lost the Dask scheduler at {self.address} ({type(err).__name__}: {cause}); "
                         "restart it and its workers, then run the same command again to resume")

    def submit(self, item: Item):
        try:
            return self._client.submit(_dask_task, item, self.root, self.settings, pure=False, retries=0)
        except Exception as err:  # noqa: BLE001
            raise self._lost(err) from None

    def wait_any(self, handles, timeout: float):
        from distributed import wait as dask_wait

        try:
            done, _ = dask_wait(list(handles), timeout=timeout, return_when="FIRST_COMPLETED")
        except TimeoutError:
            return set()
        except Exception as err:  # noqa: BLE001
            raise self._lost(err) from None
        return set(done)

    def result(self, handle):
        """The item's result; a result lost with its worker is waited for while the cluster has workers."""
        while True:
            if handle.status == "cancelled" or self._client.status not in ("running", "connecting"):
                raise self._lost(RuntimeError(f"the client is {self._client.status}"))
            try:
                return handle.result(timeout=POLL_SECONDS)
            except TimeoutError:
                self.check()

    def check(self) -> None:
        """Raise :class:`FarmError` once the cluster has had no worker for ``worker_timeout`` seconds."""
        if self._client.status not in ("running", "connecting"):
            raise self._lost(RuntimeError(f"the client is {self._client.status}"))
        if self._workers():
            self._no_workers_since = None
            return
        now = time.monotonic()
        if self._no_workers_since is None:
            self._no_workers_since = now
        elif now - self._no_workers_since > self.worker_timeout:
            raise FarmError(f"every Dask worker left the scheduler at {self.address} and none came back in "
                            f"{self.worker_timeout:g} s; start workers, then run the same command again to resume")

    def restart(self) -> None:
        pass  # the scheduler reschedules work of a lost worker itself

    def close(self) -> None:
        self._client.close()

    def terminate(self) -> None:
        try:
            self._client.cancel(list(self._client.futures.values()), force=True)
        except Exception:  # noqa: BLE001 - the scheduler may be gone already
            pass
        self.close()


# ----------------------------------------------------------------- driver


@dataclass(frozen=True, kw_only=True)
class FarmReport:
    done: list[dict[str, Any]]
    failed: list[dict[str, Any]]
    wall_seconds: float


def run_items(
    items: list[Item],
    executor: Any,
    *,
    retries: int,
    on_done: Callable[[dict[str, Any]], None],
    on_failed: Callable[[Item, str, int], None],
    on_attempt_failed: Callable[[Item, str, int], None] = lambda item, error, attempt: None,
    stall_seconds: float = STALL_SECONDS,
) -> FarmReport:
    """Render ``items`` on ``executor``; retry a failing item up to ``retries`` times.

    At most ``executor.capacity`` items are in flight, so a lost worker costs only the
    items it held. A worker process that dies breaks the pool: the pool is restarted
    and every item it held counts one failed attempt. A worker that cannot build its
    renderer, or ``stall_seconds`` (> 0) with no item finished, raises
    :class:`~vaserender.errors.FarmError`; an item's ``OSError`` of
    :data:`~vaserender.io.FOLDER_ERRNOS` is raised (every item would meet it).
    """
    start = time.perf_counter()
    last_progress = time.monotonic()
    queue = deque(items)
    attempts: dict[int, int] = {}
    inflight: dict[Any, Item] = {}
    done, failed = [], []

    def failure(item: Item, error: str) -> None:
        attempts[item.index] = attempts.get(item.index, 0) + 1
        on_attempt_failed(item, error, attempts[item.index])
        if attempts[item.index] <= retries:
            queue.appendleft(item)
        else:
            failed.append({"index": item.index, "vase_id": item.vase_id, "error": error, "attempts": attempts[item.index]})
            on_failed(item, error, attempts[item.index])

    def finished(item: Item, result: dict[str, Any]) -> None:
        result = {**result, **commit_item(Path(executor.root), result)}
        result["attempts"] = attempts.get(item.index, 0) + 1
        done.append(result)
        on_done(result)

    while queue or inflight:
        broken = False
        while queue and len(inflight) < executor.capacity:
            item = queue.popleft()
            try:
                inflight[executor.submit(item)] = item
            except BrokenProcessPool:  # the pool broke since the last wait
                queue.appendleft(item)
                broken = True
                break
        if not broken:
            ready = executor.wait_any(inflight, timeout=POLL_SECONDS)
            if ready:
                last_progress = time.monotonic()
            else:
                executor.check()
                if stall_seconds > 0 and time.monotonic() - last_progress > stall_seconds:
                    raise FarmError(f"no item finished in {stall_seconds:g} s ({len(inflight)} in flight); "
                                    "check the workers, then run the same command again to resume")
            for handle in ready:
                item = inflight.pop(handle)
                try:
                    result = executor.result(handle)
                except BrokenProcessPool:
                    broken = True
                    failure(item, "the worker process died")
                except WorkerStartError as err:
                    raise FarmError(str(err)) from None
                except FarmError:
                    raise
                except OSError as err:
                    if err.errno in FOLDER_ERRNOS:
                        raise  # every item would meet it: the build stops, to be resumed
                    failure(item, "".join(traceback.format_exception_only(type(err), err)).strip())
                except Exception as err:  # noqa: BLE001 - any item error is recorded and retried
                    failure(item, "".join(traceback.format_exception_only(type(err), err)).strip())
                else:
                    finished(item, result)
        if broken:
            for handle, item in list(inflight.items()):
                try:  # an item may have finished before the pool broke
                    finished(item, executor.result(handle))
                except Exception:  # noqa: BLE001
                    failure(item, "the worker process died")
            inflight.clear()
            executor.restart()
    return FarmReport(done=done, failed=failed, wall_seconds=time.perf_counter() - start)


def append_line(path: Path, record: dict[str, Any]) -> None:
    """Append one JSON line and make it durable (the ledger and failure list)."""
    try:
        with open(path, "a", encoding="utf-8") as f:
            f.write(json.dumps(record, sort_keys=True) + "\n")
            f.flush()
            os.fsync(f.fileno())
    except OSError as err:
        raise os_error_at(err, path) from None

