"""The one path from a vase to its image files on disk.

``vaserender render``, the dataset farm's workers and ``bench render`` all go through
:func:`render_to_files`: each image is rendered with its vase's seed for that
orientation (the scheme of :mod:`vaserender.render.output`, see :func:`job_vases`),
stamped with its vase id, and written (PNG, and EXR when asked) atomically by one background thread while the next image renders. Every
written file comes back with its SHA-256.

The PNG's text metadata is the image's own (studio, its digest, quality settings with
the size, seed, software versions, orientation, genotype) plus the vase id: nothing
about the caller, so the same genotype, studio, quality, size and seed give the same
bytes whoever renders them.
"""

from __future__ import annotations

import dataclasses
import os
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator, Protocol, Sequence

from vaserender.io import sha256_file
from vaserender.core.genotype import Genotypes
from vaserender.render.images import AOV_PNG_FOLDER, aov_png_names, write_aov_pngs, write_exr, write_png
from vaserender.render.mitsuba import RenderedImage, Renderer
from vaserender.render.output import ORIENTATIONS, check_orientation, check_vase_id, image_name, item_seeds

#: Images rendered but not yet on disk, at most: bounds the memory held by the writer.
MAX_PENDING = 2


@dataclass(frozen=True, kw_only=True)
class Vase:
    """One vase to render.

    ``index``: its place in the job. ``genotype``: a batch of one vase. ``seeds``: the
    render seeds ``(upright, inverted)``, :func:`~vaserender.render.output.item_seeds` of
    the job seed and ``index`` (see :func:`job_vases`). ``folder``: where its PNGs go,
    relative to the output folder (``""``: the output folder itself; a dataset: the split).
    """

    index: int
    vase_id: str
    genotype: Genotypes
    seeds: tuple[int, int]
    folder: str = ""


def job_vases(ids: Sequence[str], genotypes: Genotypes, *, job_seed: int) -> list[Vase]:
    """The vases of a job in order: vase ``i`` is ``ids[i]``, ``genotypes[i]``, seeded by ``(job_seed, i)``.

    Item ``i`` of a dataset job with seed ``job_seed`` has the same seeds, so the same
    vases in the same order render the dataset's images.
    """
    return [Vase(index=i, vase_id=check_vase_id(vid), genotype=genotypes[i], seeds=item_seeds(job_seed, i))
            for i, vid in enumerate(ids)]


class RenderFunction(Protocol):
    """Renders ``vase`` the given way up with ``seed``; ``aovs``: with the EXR's extra channels."""

    def __call__(self, vase: Vase, *, orientation: str, seed: int, aovs: bool) -> RenderedImage: ...


@dataclass(frozen=True, kw_only=True)
class WrittenFile:
    """A file on disk: its path relative to the output folder (``/``-separated) and its SHA-256 (hex)."""

    path: str
    sha256: str


@dataclass(frozen=True, kw_only=True)
class ImageOutcome:
    """One image of one vase, once its files are on disk or once it failed.

    ``files``: the PNG, then the EXR and the mask and depth PNGs when asked (empty on
    failure). ``error``: what went wrong, else None. ``image``: the rendered image (None
    when rendering failed); drop it once used, it holds the pixels.
    """

    vase: Vase
    orientation: str
    seed: int
    files: tuple[WrittenFile, ...] = ()
    error: Exception | None = None
    image: RenderedImage | None = None


def renderer_function(renderer: Renderer) -> RenderFunction:
    """The :class:`RenderFunction` of a long-lived :class:`~vaserender.render.mitsuba.Renderer`."""

    def render(vase: Vase, *, orientation: str, seed: int, aovs: bool) -> RenderedImage:
        return renderer.render(vase.genotype, 0, orientation=orientation, seed=seed, aovs=aovs)

    return render


def write_image(root: Path, image: RenderedImage, stem: str, *, folder: str = "",
                exr_folder: str | None = None, aov_png: bool = False) -> tuple[WrittenFile, ...]:
    """Write ``image`` as ``folder/stem.png`` (and ``exr_folder/stem.exr`` when ``exr_folder`` is given).

    With ``aov_png``, its mask and depth PNGs go to ``folder/aov/`` (:func:`~vaserender.render.images.aov_png_names`).
    All are written atomically; returns them with their SHA-256.
    """
    def place(sub: str, name: str) -> tuple[str, Path]:
        rel = f"{sub}/{name}" if sub else name
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        return rel, root / rel

    rel, path = place(folder, f"{stem}.png")
    write_png(path, image, alpha=image.alpha)
    out = [WrittenFile(path=rel, sha256=sha256_file(path))]
    if exr_folder is not None:
        rel, path = place(exr_folder, f"{stem}.exr")
        write_exr(path, image)
        out.append(WrittenFile(path=rel, sha256=sha256_file(path)))
    if aov_png:
        sub = f"{folder}/{AOV_PNG_FOLDER}" if folder else AOV_PNG_FOLDER
        (mask_rel, mask_path), (depth_rel, depth_path) = (place(sub, name) for name in aov_png_names(stem))
        write_aov_pngs(mask_path, depth_path, image)
        out += [WrittenFile(path=r, sha256=sha256_file(p)) for r, p in ((mask_rel, mask_path), (depth_rel, depth_path))]
    return tuple(out)


def render_to_files(
    render: RenderFunction, vases: Iterable[Vase], root: str | os.PathLike, *,
    orientations: Sequence[str] = ORIENTATIONS, exr: bool = False, exr_folder: str | None = None,
    aov_png: bool = False,
) -> Iterator[ImageOutcome]:
    """Render ``orientations`` of each vase and write them under ``root``; yields one outcome per image.

    Image ``(vase, orientation)`` is rendered with the vase's seed for that orientation
    and named ``<vase_id>_<orientation>``. Its PNG goes to
    ``root/vase.folder``; with ``exr``, its EXR (with AOVs) to ``root/exr_folder``
    (default: beside the PNG); with ``aov_png``, its mask and depth PNGs to
    ``root/vase.folder/aov``. Files are written on one background thread while the
    next image renders; outcomes come in render order, each once its files are on disk.
    An image that fails to render or to write is yielded with its ``error`` and the
    next one goes on. Closing the iterator early waits for the writes in flight.
    """
    root = Path(root)
    wanted = tuple(check_orientation(o) for o in orientations)
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="vaserender-writer") as writer:
        pending: deque[tuple[ImageOutcome, Future]] = deque()

        def finished(block: bool) -> Iterator[ImageOutcome]:
            while pending and (block or pending[0][1].done()):
                outcome, future = pending.popleft()
                try:
                    yield dataclasses.replace(outcome, files=future.result())
                except Exception as err:  # noqa: BLE001 - reported with the image, the job goes on
                    yield dataclasses.replace(outcome, error=err)

        for vase in vases:
            for orientation in wanted:
                seed = vase.seeds[ORIENTATIONS.index(orientation)]
                outcome = ImageOutcome(vase=vase, orientation=orientation, seed=seed)
                try:
                    stem = image_name(vase.vase_id, orientation)
                    image = render(vase, orientation=orientation, seed=seed, aovs=exr or aov_png)
                except Exception as err:  # noqa: BLE001 - one bad vase must not stop the job
                    yield from finished(block=True)
                    yield dataclasses.replace(outcome, error=err)
                    continue
                image = dataclasses.replace(image, metadata={**image.metadata, "vase_id": vase.vase_id})
                exr_dir = (vase.folder if exr_folder is None else exr_folder) if exr else None
                future = writer.submit(write_image, root, image, stem, folder=vase.folder, exr_folder=exr_dir,
                                       aov_png=aov_png)
                pending.append((dataclasses.replace(outcome, image=image), future))
                if len(pending) > MAX_PENDING:
                    pending[0][1].exception()  # wait for the oldest write
                yield from finished(block=False)
        yield from finished(block=True)


__all__ = [
    "MAX_PENDING",
    "ImageOutcome",
    "RenderFunction",
    "Vase",
    "WrittenFile",
    "job_vases",
    "render_to_files",
    "renderer_function",
    "write_image",
]
