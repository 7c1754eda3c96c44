"""The render farm: workers that render items, and the driver loop that feeds them.

Each worker process keeps one long-lived renderer (one scene per studio and quality)
and writes an item's images under temporary names, renames them, and writes the
item's sidecar (its files' checksums) last: a sidecar marks the item done. Only the
driver appends to the ledger. Executors: embedded worker processes (the default, no
servers) or a Dask distributed cluster (``tcp://host:port``).
"""

from __future__ import annotations

import importlib
import json
import os
import time
import traceback
from collections import deque
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Protocol

from vaserender.io import write_json
from vaserender.data.formats import item_files
from vaserender.data.job import Item
from vaserender.render.pipeline import RenderFunction, Vase, render_to_files, renderer_function

SIDECAR_DIR = "items"
#: Folder of the EXRs in a dataset (the PNGs go in their split's folder).
AOV_DIR = "aov"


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
            module, attr = self.settings.renderer.split(":")
            self._render = None  # free the old scene before building the new one
            self._render = getattr(importlib.import_module(module), attr)(self.settings)
            self._items = 0
        return self._render

    def run(self, item: Item, root: str) -> dict[str, Any]:
        """Render both orientations of ``item`` into ``root``; returns the sidecar and timings.

        The images go through :func:`~vaserender.render.pipeline.render_to_files` (the
        upright image is written while the inverted one renders); the sidecar is written
        once every file is on disk. An image that fails fails the item.
        """
        base = Path(root)
        render = self._renderer()
        vase = Vase(index=item.index, vase_id=item.vase_id, genotype=item.genotypes(), seeds=item.seeds,
                    folder=item.split)
        start = time.perf_counter()
        outcomes = list(render_to_files(render, [vase], base, exr=self.settings.exr, exr_folder=AOV_DIR,
                                        aov_png=self.settings.aov_png))
        seconds = time.perf_counter() - start
        for outcome in outcomes:
            if outcome.error is not None:
                raise outcome.error
        files = {f.path: f.sha256 for outcome in outcomes for f in outcome.files}
        wanted = [name for name, on in (("exr", self.settings.exr), ("aov-png", self.settings.aov_png)) if on]
        expected = item_files(item, wanted)
        if sorted(files) != sorted(expected):
            raise RuntimeError(f"item {item.index} wrote {sorted(files)}, not the job's {sorted(expected)}")
        sidecar = {"index": item.index, "vase_id": item.vase_id, "files": files}
        write_json(sidecar_path(base, item.index), sidecar)
        self._items += 1
        return {**sidecar, "render_seconds": seconds, "worker": os.getpid()}


# ----------------------------------------------------------------- executors


class Executor(Protocol):
    capacity: int

    def submit(self, item: Item) -> Any: ...
    def wait_any(self, handles: Iterable[Any]) -> set[Any]: ...
    def result(self, handle: Any) -> dict[str, Any]: ...
    def restart(self) -> None: ...
    def close(self) -> None: ...


_process_worker: Worker | None = None  # one per worker process, set by the pool initializer


def _init_process(settings: RenderSettings) -> None:
    global _process_worker
    _process_worker = Worker(settings)


def _process_task(item: Item, root: str) -> dict[str, Any]:
    return _process_worker.run(item, root)


class EmbeddedExecutor:
    """Worker processes on this machine (spawned, so no renderer state is forked)."""

    def __init__(self, settings: RenderSettings, root: Path, *, workers: int = 1):
        import multiprocessing

        self.settings, self.root, self.workers = settings, str(root), workers
        self.capacity = 2 * workers  # one queued item per worker hides the hand-over
        self._context = multiprocessing.get_context("spawn")
        self._pool = self._start()

    def _start(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(
            max_workers=self.workers, mp_context=self._context, initializer=_init_process,
            initargs=(self.settings,),
        )

    def submit(self, item: Item):
        return self._pool.submit(_process_task, item, self.root)

    def wait_any(self, handles):
        done, _ = wait(list(handles), return_when=FIRST_COMPLETED)
        return set(done)

    def result(self, handle):
        return handle.result()

    def restart(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._pool = self._start()

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)

    def terminate(self) -> None:
        for process in list(getattr(self._pool, "_processes", {}).values()):
            process.terminate()
        self._pool.shutdown(wait=False, cancel_futures=True)


def _dask_task(item: Item, root: str, settings: RenderSettings) -> dict[str, Any]:
    from distributed import get_worker

    worker = get_worker()
    state = getattr(worker, "_vaserender_worker", None)
    if state is None or state.settings != settings:
        state = Worker(settings)
        worker._vaserender_worker = state  # one renderer per Dask worker, kept between tasks
    return state.run(item, root)


class DaskExecutor:
    """Items as tasks on a Dask distributed cluster; workers must see the dataset folder."""

    def __init__(self, settings: RenderSettings, root: Path, *, address: str):
        from distributed import Client

        self.settings, self.root = settings, str(Path(root).resolve())
        try:
            self._client = Client(address, timeout="20s")
        except OSError as err:
            from vaserender.errors import VaserenderError

            raise VaserenderError(f"cannot reach the Dask scheduler at {address} ({err})") from None
        workers = len(self._client.scheduler_info().get("workers", {}))
        self.capacity = max(1, 2 * workers)

    def submit(self, item: Item):
        return self._client.submit(_dask_task, item, self.root, self.settings, pure=False, retries=0)

    def wait_any(self, handles):
        from distributed import wait as dask_wait

        done, _ = dask_wait(list(handles), return_when="FIRST_COMPLETED")
        return set(done)

    def result(self, handle):
        return handle.result()

    def restart(self) -> None:
        pass  # the scheduler reschedules work of a lost worker itself

    def close(self) -> None:
        self._client.close()

    def terminate(self) -> None:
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
) -> FarmReport:
    """Render ``items`` on ``executor``; retry a failing item up to ``retries`` times.

    At most ``executor.capacity`` items are in flight, so a lost worker costs only the
    items it held. A worker process that dies breaks the pool: the pool is restarted
    and every item it held counts one failed attempt.
    """
    start = time.perf_counter()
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
            for handle in executor.wait_any(inflight):
                item = inflight.pop(handle)
                try:
                    result = executor.result(handle)
                except BrokenProcessPool:
                    broken = True
                    failure(item, "the worker process died")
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
    with open(path, "a", encoding="utf-8") as f:
        f.write(json.dumps(record, sort_keys=True) + "\n")
        f.flush()
        os.fsync(f.fileno())

