"""``bench farm``: how much of the workers' time goes into rendering."""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

from vaserender.data.build import load_spec
from vaserender.data.sources import expand_sources
from vaserender.data.farm import EmbeddedExecutor, RenderSettings, run_items
from vaserender.data.job import make_items


def bench_farm(*, items: int = 200, size: int = 128, quality: str = "draft", workers: int = 1, seed: int = 0) -> dict:
    """Render ``items`` vases (two images each) and report pipeline efficiency and overhead.

    Efficiency = summed in-worker item time / (wall time x workers), wall time from the
    first submission to the last result (the renderer is built before the clock starts).
    """
    with tempfile.TemporaryDirectory(prefix="vaserender-bench-") as tmp:
        root = Path(tmp)
        spec = load_spec(None, {"seed": seed, "quality": quality, "size": size,
                                "sources": [{"kind": "random", "count": items}]}, base=root)
        expansion = expand_sources(spec, base=root)
        job_items = make_items(spec, expansion.ids, expansion.sources, expansion.genotypes)
        cores = os.cpu_count() or 1
        settings = RenderSettings(studio=spec.studio, quality=quality, size=size, threads=max(1, cores // workers))
        executor = EmbeddedExecutor(settings, root, workers=workers)
        run_items(job_items[:workers], executor, retries=0, on_done=lambda r: None, on_failed=lambda *a: None)
        start = time.perf_counter()
        report = run_items(job_items, executor, retries=0, on_done=lambda r: None, on_failed=lambda *a: None)
        wall = time.perf_counter() - start
        executor.close()
    busy = sum(r["render_seconds"] for r in report.done)
    return {
        "benchmark": "farm",
        "items": items,
        "images": 2 * len(report.done),
        "size": size,
        "quality": quality,
        "workers": workers,
        "threads_per_worker": settings.threads,
        "cores": cores,
        "wall_seconds": round(wall, 3),
        "worker_busy_seconds": round(busy, 3),
        "pipeline_efficiency": round(busy / (wall * workers), 4),
        "overhead_ms_per_item": round(1000 * (wall * workers - busy) / items, 2),
        "images_per_second": round(2 * len(report.done) / wall, 2),
        "failed": len(report.failed),
    }
