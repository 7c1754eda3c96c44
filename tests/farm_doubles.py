"""A stand-in renderer for tests about the farm (scheduling, retries, resume), not the renderer.

It draws the vase's silhouette from its profile, so images still differ per vase and
orientation. Environment variables make chosen items misbehave:
``VASERENDER_TEST_FAIL_ITEM`` (always raises; with ``VASERENDER_TEST_FAIL_ORIENTATION``
only that orientation does, after the other one is written),
``VASERENDER_TEST_DIE_ITEM`` with ``VASERENDER_TEST_MARKS`` (the worker process dies on
the item's first attempt), and ``VASERENDER_TEST_SLOW`` (seconds each image takes).
:func:`dying_renderer` is a renderer whose worker process dies while it starts.
"""

import os
import time
from pathlib import Path

import numpy as np

from vaserender.core.profile import profiles
from vaserender.render.mitsuba import RenderedImage


def silhouette_renderer(settings):
    size = settings.size

    def render(vase, *, orientation, seed, aovs):
        time.sleep(float(os.environ.get("VASERENDER_TEST_SLOW", "0")))
        if str(vase.index) == os.environ.get("VASERENDER_TEST_FAIL_ITEM") and os.environ.get(
                "VASERENDER_TEST_FAIL_ORIENTATION", orientation) == orientation:
            raise RuntimeError(f"item {vase.index} cannot be rendered {orientation}")
        if str(vase.index) == os.environ.get("VASERENDER_TEST_DIE_ITEM"):
            mark = Path(os.environ["VASERENDER_TEST_MARKS"]) / f"died-{vase.index}"
            if not mark.exists():
                mark.write_text("x")
                os._exit(17)
        g = vase.genotype.flip() if orientation == "inverted" else vase.genotype
        p = profiles(g)
        rows = np.interp(np.linspace(5, 0, size), p.height[0], p.radius[0])
        cols = np.abs(np.linspace(-3.5, 3.5, size))
        mask = (cols[None, :] <= rows[:, None]).astype(np.float32)
        rgba = np.ones((size, size, 4), np.float32)
        rgba[..., :3] -= 0.8 * mask[..., None]
        return RenderedImage(rgba=rgba, metadata={"seed": seed, "orientation": orientation, "studio": "double"})

    return render


def dying_renderer(settings):
    os._exit(3)  # as a worker killed while it loads the renderer (out of memory, a broken library)


def dataset_bytes(root: Path) -> dict[str, bytes]:
    """Every file listed in a dataset's manifest, and the manifest itself: what "byte-identical" compares."""
    from vaserender.data.verify import MANIFEST

    listed = [line.split("  ", 1)[1] for line in (root / MANIFEST).read_text().splitlines()]
    return {rel: (root / rel).read_bytes() for rel in listed + [MANIFEST]}
