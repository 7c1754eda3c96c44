"""The render benchmark: our presets against the naive recipe, side by side in one run.

Measured (never asserted by a test; ``vaserender bench render`` prints the JSON):

* seconds per image, from the mesh to the PNG on disk, each recipe rendering its
  vases in blocks (two rounds in opposite order, to share the machine's load), for
  (a) the naive recipe a
  newcomer writes (a fresh ``mi.load_dict`` scene per image, independent sampler,
  64 spp, path depth 6) and (b) each quality preset of a long-lived
  :class:`~vaserender.render.mitsuba.Renderer`; the first image (kernel compilation) is
  reported apart;
* the PSNR of each against a high-spp reference of the same scene (tone-mapped
  images), on the first few vases, and its mean and 99th-percentile ꟻLIP; the
  reference is rendered in passes of ``pass_spp`` with the independent sampler and
  path depth 6;
* the figure-ground contrast of those images (the luminance step along the outline)
  and, optionally, over many random viable vases (:func:`contrast_survey`);
* a crop sheet: for each reference vase, the reference, each preset and its ꟻLIP
  map side by side (:func:`crop_sheet`);
* resident memory after N1 and after N2 consecutive renders;
* optionally, candidate settings (sampler, spp, depth, denoiser) with their time and
  PSNR: how the presets were chosen.
"""

from __future__ import annotations

import dataclasses
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from vaserender.errors import ParameterError
from vaserender.bench import cycles
from vaserender.bench.metrics import (Reference, contrast_summary, flip_map, flip_summary, outline_steps, psnr_db,
                                      reference_mse)
from vaserender.core.calibration import viable_sample
from vaserender.core.genotype import Genotypes, sample
from vaserender.render.pipeline import RenderFunction, Vase, job_vases, render_to_files, renderer_function
from vaserender.render.studio import SURVEY_FLIP, SURVEY_PSNR_DB, Quality, Studio, load_quality, load_studio

#: Mitsuba's path tracer with a separate guide pass (the presets before the plate path tracer).
_TRACED = dict(backdrop_light="traced", outline_spp=0)
#: (label, overrides of the standard preset) tried when ``candidates`` is on.
CANDIDATES: list[tuple[str, dict[str, Any]]] = [
    ("traced: orthogonal 25 spp, depth 6",
     dict(_TRACED, sampler="orthogonal", spp=25, denoise="none", max_depth=6)),
    ("traced: independent 1 spp + OIDN fast, guides 1 spp, depth 6",
     dict(_TRACED, sampler="independent", spp=1, denoise="fast", guide_spp=1, max_depth=6)),
    ("traced: independent 1 spp + OIDN fast, guides 4 spp, depth 6",
     dict(_TRACED, sampler="independent", spp=1, denoise="fast", guide_spp=4, max_depth=6)),
    ("traced: orthogonal 4 spp + OIDN fast, guides 4 spp, depth 6",
     dict(_TRACED, sampler="orthogonal", spp=4, denoise="fast", guide_spp=4, max_depth=6)),
    ("traced: orthogonal 9 spp + OIDN high, guides 16 spp, depth 6",
     dict(_TRACED, sampler="orthogonal", spp=9, denoise="high", guide_spp=16, max_depth=6)),
    ("traced: multijitter 4 spp + OIDN fast, guides 4 spp, depth 6", dict(_TRACED, spp=4)),
    ("traced: multijitter 6 spp + OIDN fast, guides 4 spp, depth 6 (the former standard)", dict(_TRACED, spp=6)),
    ("plate: multijitter 1 spp + OIDN fast, no outline pass", dict(spp=1, outline_spp=0)),
    ("plate: multijitter 1 spp + OIDN fast, outline 16 spp", dict(spp=1, outline_spp=16)),
    ("plate: multijitter 2 spp + OIDN fast, no outline pass", dict(spp=2, outline_spp=0)),
    ("plate: multijitter 2 spp + OIDN fast, outline 16 spp", dict(spp=2, outline_spp=16)),
    ("plate: multijitter 2 spp + OIDN fast, outline 32 spp", dict(spp=2, outline_spp=32)),
    ("plate: multijitter 3 spp + OIDN fast, outline 16 spp", dict(spp=3, outline_spp=16)),
    ("plate: multijitter 4 spp + OIDN fast, outline 16 spp", dict(spp=4, outline_spp=16)),
]


def rss_bytes() -> int:
    """Current resident memory of this process (Linux ``/proc``; max RSS elsewhere)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except OSError:
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def default_cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "vaserender" / "references"


#: Mesh resolution of the references: finer than any preset's, so a preset's coarser
#: mesh counts in its error.
REFERENCE_SEGMENTS = 192
REFERENCE_SUBDIVISIONS = 6


def check_reference_spp(spp: int, pass_spp: int = 64) -> None:
    """Raise :class:`ParameterError` unless ``spp`` splits into two equal halves of passes of ``pass_spp``."""
    if spp < 2 * pass_spp or spp % (2 * pass_spp):
        raise ParameterError(f"reference spp must be a multiple of {2 * pass_spp} "
                         f"(two halves of passes of {pass_spp}), got {spp}")


def reference_image(
    studio: Studio, genotypes: Genotypes, index: int, *, size: int, spp: int, threads: int | None,
    pass_spp: int = 64, max_depth: int = 6, seed: int = 1_000_003, cache_dir: Path | None = None,
) -> Reference:
    """A converged image: ``spp / pass_spp`` (at least 2) independent passes, kept as two halves.

    Independent sampler, path depth ``max_depth``, the mesh at ``REFERENCE_SEGMENTS`` x
    ``REFERENCE_SUBDIVISIONS``; images with alpha are kept laid over white (opaque). With ``cache_dir``, a reference is kept as ``.npy`` under
    a key of everything it depends on (studio content, vase, size, spp, depth, mesh,
    seed, software) and reused.
    """
    from vaserender.io import atomic_path
    from vaserender.render.mitsuba import Renderer, check_backend

    check_reference_spp(spp, pass_spp)
    cached = None
    if cache_dir is not None:
        versions = check_backend(threads)
        key = "-".join([studio.digest(), genotypes[index].ids()[0], str(size), str(spp), str(pass_spp),
                        str(max_depth), f"{REFERENCE_SEGMENTS}x{REFERENCE_SUBDIVISIONS}", str(seed),
                        versions["mitsuba"], versions["drjit"], "halves" if studio.shaded else "halves-coverage"])
        cached = Path(cache_dir) / f"{key}.npy"
        cached_mask = cached.with_name(f"{key}-mask.npy")
        if cached.is_file() and cached_mask.is_file():
            return Reference(halves=np.load(cached), mask=np.load(cached_mask))
    passes = spp // pass_spp
    # aov_spp too: a flat studio's image is its coverage pass.
    quality = dataclasses.replace(load_quality("standard"), name="reference", sampler="independent",
                                  spp=pass_spp, aov_spp=pass_spp, denoise="none", max_depth=max_depth, rr_depth=5,
                                  backdrop_light="traced",
                                  segments=REFERENCE_SEGMENTS, subdivisions=REFERENCE_SUBDIVISIONS)
    sums = np.zeros((2, size, size, 4), np.float64)
    with Renderer(studio, quality, size=size, threads=threads) as r:
        for p in range(passes):
            image = r.render(genotypes, index, seed=seed + p, aovs=p == 0)
            if p == 0:
                mask = image.aovs["mask"]
            rgba = image.rgba.astype(np.float64)
            # Laid over white (as tone_mapped sees it) before averaging: straight colours
            # of half-covered pixels do not average.
            a = rgba[..., 3:4]
            sums[p % 2, ..., :3] += rgba[..., :3] * a + (1.0 - a)
            sums[p % 2, ..., 3] += 1.0
    halves = (sums / np.array([(passes + 1) // 2, passes // 2])[:, None, None, None]).astype(np.float32)
    if cached is not None:
        for path, array in ((cached_mask, mask), (cached, halves)):
            with atomic_path(path) as tmp:
                with open(tmp, "wb") as f:
                    np.save(f, array)
    return Reference(halves=halves, mask=mask)


def _summary(first: float, blocks: Sequence[tuple[float, int]]) -> dict[str, Any]:
    """Timings: the first image (kernel compilation) alone, then blocks of ``(seconds, images)``."""
    seconds = sum(t for t, _ in blocks)
    images = sum(n for _, n in blocks)
    steady = seconds / images if images else first
    return {
        "first_image_s": round(first, 4),
        "s_per_image": round(steady, 4),
        "blocks_s_per_image": [round(t / n, 4) for t, n in blocks if n],
        "images_per_s": round(1.0 / steady, 3),
    }


class _Recipe:
    """One recipe timed like a farm worker: its images go through
    :func:`~vaserender.render.pipeline.render_to_files` (each PNG written on a
    background thread while the next image renders, as ``vaserender render`` and the
    farm's workers do), a block's time running until its last file is on disk."""

    def __init__(self, name: str, render: RenderFunction, vases: Sequence[Vase], out_dir: Path,
                 references: dict[int, Reference]):
        self.name, self._render, self._out, self._refs = name, render, out_dir, references
        self._vases = [dataclasses.replace(v, folder=name) for v in vases]
        self.first = 0.0
        self.blocks: list[tuple[float, int]] = []
        self.mse: dict[int, float] = {}
        self.flip: dict[int, np.ndarray] = {}
        self.contrast: dict[int, dict[str, float]] = {}
        self.images: dict[int, np.ndarray] = {}

    def warm_up(self, index: int) -> None:
        t = time.perf_counter()
        images = self._run([index])
        self.first = time.perf_counter() - t
        self._score(images)

    def block(self, indices: Sequence[int]) -> None:
        t = time.perf_counter()
        images = self._run(indices)
        self.blocks.append((time.perf_counter() - t, len(indices)))
        self._score(images)

    def _run(self, indices: Sequence[int]) -> dict[int, Any]:
        """Render and write the upright images of ``indices``; the images of those with a reference."""
        kept = {}
        vases = [self._vases[i] for i in indices]
        for outcome in render_to_files(self._render, vases, self._out, orientations=("upright",)):
            if outcome.error is not None:
                raise outcome.error
            i = outcome.vase.index
            if i in self._refs and i not in self.mse:
                kept[i] = outcome.image
        return kept

    def _score(self, images: dict[int, Any]) -> None:
        from vaserender.render.mitsuba import tone_mapped

        for i, image in images.items():
            ref = self._refs[i]
            self.mse[i] = reference_mse(image.rgba, ref)
            self.flip[i] = flip_map(image.rgba, ref.image)
            self.images[i] = image.rgba
            # The outline of the reference's coverage: the vase's silhouette, whatever the recipe.
            self.contrast[i] = contrast_summary(outline_steps(tone_mapped(image.rgba), ref.mask))

    def report(self, settings: dict[str, Any]) -> dict[str, Any]:
        """Timings, and PSNR against the references: as measured, and with the reference's
        own noise taken out (``MSE - noise_mse``: what the PSNR against a noise-free
        image would be; inf when the image is indistinguishable from the reference)."""
        done = sorted(self.mse)
        scores = [psnr_db(self.mse[i]) for i in done]
        corrected = [psnr_db(self.mse[i] - self._refs[i].noise_mse) for i in done]
        out = {"settings": settings, **_summary(self.first, self.blocks), "psnr_db": scores,
               "psnr_mean_db": psnr_db(statistics.fmean(self.mse[i] for i in done)) if done else None,
               "psnr_noise_free_db": corrected,
               "psnr_noise_free_mean_db": psnr_db(statistics.fmean(self.mse[i] - self._refs[i].noise_mse for i in done))
               if done else None}
        if done:
            out["flip"] = [flip_summary(self.flip[i]) for i in done]
            out.update(flip_summary(np.stack([self.flip[i] for i in done])))
            out["contrast"] = [self.contrast[i] for i in done]
        return out


NAIVE_SETTINGS = {"recipe": "mi.load_dict per image", "sampler": "independent", "spp": 64, "max_depth": 6}


def _naive_render(studio: Studio, quality: Quality, size: int) -> RenderFunction:
    from vaserender.render.mitsuba import RenderedImage, render_naive, vase_mesh

    def render(vase: Vase, *, orientation: str, seed: int, aovs: bool) -> RenderedImage:
        arrays = vase_mesh(vase.genotype, 0, orientation=orientation, segments=quality.segments,
                           subdivisions=quality.subdivisions)
        rgba = render_naive(studio, arrays, size=size, spp=NAIVE_SETTINGS["spp"],
                            max_depth=NAIVE_SETTINGS["max_depth"], seed=seed)
        return RenderedImage(rgba=rgba, metadata={"recipe": "naive"})

    return render


def time_preset(
    studio: Studio, quality: Quality, genotypes: Genotypes, *, size: int, threads: int | None,
    out_dir: Path, references: dict[int, Reference], seed: int = 0,
) -> dict[str, Any]:
    """Seconds per image (mesh to PNG on disk) and PSNR of a long-lived renderer."""
    from vaserender.render.mitsuba import Renderer

    t0 = time.perf_counter()
    renderer = Renderer(studio, quality, size=size, threads=threads)
    setup = time.perf_counter() - t0
    with renderer:
        recipe = _Recipe(quality.name, renderer_function(renderer), job_vases(genotypes.ids(), genotypes, job_seed=seed),
                         out_dir, references)
        recipe.warm_up(0)
        recipe.block(range(1, len(genotypes)))
        return {"setup_s": round(setup, 3), **recipe.report(renderer.settings())}


def side_by_side(
    studio: Studio, qualities: Sequence[Quality], genotypes: Genotypes, *, size: int, threads: int | None,
    out_dir: Path, references: dict[int, Reference], naive: bool = True, seed: int = 0,
) -> tuple[dict[str, Any], dict[str, "_Recipe"]]:
    """Naive recipe and presets side by side in one run, each in blocks of vases.

    Vase ``i`` is rendered with the seed of item ``i`` of a job with ``seed``, in every recipe.

    Every recipe first renders vase 0 alone (its kernels compile: ``first_image_s``),
    then vases 1.. in two rounds of blocks. Returns the reports ``{"naive": {...},
    "<preset>": {...}}`` and the recipes (their images and ꟻLIP maps of the reference vases).
    """
    from vaserender.render.mitsuba import Renderer, check_backend

    check_backend(threads)
    renderers = {q.name: Renderer(studio, q, size=size, threads=threads) for q in qualities}
    vases = job_vases(genotypes.ids(), genotypes, job_seed=seed)
    recipes = {}
    if naive:  # on the standard preset's mesh
        recipes["naive"] = _Recipe("naive", _naive_render(studio, load_quality("standard"), size), vases,
                                   out_dir, references)
    for name, r in renderers.items():
        recipes[name] = _Recipe(name, renderer_function(r), vases, out_dir, references)
    try:
        for recipe in recipes.values():
            recipe.warm_up(0)
        # Each recipe renders its vases in a block, as a farm worker does; two rounds in
        # opposite order (odd vases, then even ones) share slow drifts in the machine's
        # load. Interleaving recipes vase by vase made every long-lived renderer pay for
        # the memory the others had just used, which no worker ever does.
        names = list(recipes)
        for round_ in range(2):
            for name in names if round_ == 0 else names[::-1]:
                recipes[name].block(range(1 + round_, len(genotypes), 2))
        reports = {name: recipe.report(dict(NAIVE_SETTINGS) if name == "naive" else renderers[name].settings())
                   for name, recipe in recipes.items()}
        return reports, recipes
    finally:
        for r in renderers.values():
            r.close()


def contrast_survey(
    studio: Studio, quality: Quality, *, vases: int = 200, size: int = 256, threads: int | None = 2,
    seed: int = 0, band: int = 2,
) -> dict[str, Any]:
    """Figure-ground contrast over ``vases`` random viable vases (upright), one image each.

    Per image: the median and the 10th percentile of the luminance step along the
    outline (:func:`~vaserender.bench.metrics.outline_steps`, ``band`` pixels either
    side). Returned: those per image, and over the images their minimum, 5th
    percentile and median, with how many images reach ``median >= 0.15`` and
    ``p10 >= 0.05`` (the survey-stimulus floor).
    """
    from vaserender.render.mitsuba import Renderer, tone_mapped

    genotypes, _ = viable_sample(np.random.default_rng(seed), vases)
    per_image = []
    with Renderer(studio, quality, size=size, threads=threads) as r:
        for i in range(len(genotypes)):
            img = r.render(genotypes, i, seed=i, aovs=True)
            per_image.append(contrast_summary(outline_steps(tone_mapped(img.rgba), img.aovs["mask"], band=band)))
    med = np.array([c["step_median"] for c in per_image])
    p10 = np.array([c["step_p10"] for c in per_image])

    def spread(v: np.ndarray) -> dict[str, float]:
        return {"min": round(float(v.min()), 4), "p5": round(float(np.percentile(v, 5)), 4),
                "median": round(float(np.median(v)), 4)}

    return {"studio": studio.name, "quality": quality.name, "size": size, "vases": len(per_image), "band_px": band,
            "step_median": spread(med), "step_p10": spread(p10),
            "images_meeting": int(np.sum((med >= 0.15) & (p10 >= 0.05))),
            "per_image": per_image}


def flip_colours(error: np.ndarray) -> np.ndarray:
    """``(h, w, 3)`` uint8 of a ꟻLIP map in [0, 1]: black (no difference) through red and yellow to white."""
    x = np.clip(np.asarray(error, np.float64), 0.0, 1.0)
    stops = [0.0, 0.35, 0.7, 1.0]
    channels = [np.interp(x, stops, v) for v in ([0, 0.9, 1, 1], [0, 0.1, 0.85, 1], [0, 0.05, 0.1, 1])]
    return (np.stack(channels, axis=-1) * 255.0 + 0.5).astype(np.uint8)


def crop_box(mask: np.ndarray, side: int) -> tuple[slice, slice]:
    """A ``side``-pixel square around the centre of the vase's coverage ``mask``, inside the image."""
    h, w = mask.shape
    side = min(side, h, w)
    ys, xs = np.nonzero(mask > 0.5)
    cy, cx = (int(ys.mean()), int(xs.mean())) if len(ys) else (h // 2, w // 2)
    y0 = min(max(cy - side // 2, 0), h - side)
    x0 = min(max(cx - side // 2, 0), w - side)
    return slice(y0, y0 + side), slice(x0, x0 + side)


def crop_sheet(
    rows: Sequence[tuple[str, Reference, Sequence[tuple[str, np.ndarray, np.ndarray]]]], path: Path, *,
    crop: int = 192,
) -> Path:
    """Write a PNG a person can compare by eye: one row per reference vase.

    ``rows``: ``(label, reference, [(preset, rgba, flip map), ...])``. Each row is the
    reference's crop, then each preset's crop of the same place and its ꟻLIP map, at
    1:1 pixels (``crop`` px squares around the vase) so noise and blotches show; a
    strip above every tile names it. Returns ``path``.
    """
    from PIL import Image, ImageDraw

    from vaserender.io import atomic_path
    from vaserender.render.mitsuba import tone_mapped

    label_h, gap = 14, 4
    tiles_per_row = [1 + 2 * len(presets) for _, _, presets in rows]
    side = min(crop, *(ref.halves.shape[1] for _, ref, _ in rows))
    width = max(tiles_per_row) * (side + gap) + gap
    height = len(rows) * (side + label_h + gap) + gap
    sheet = Image.new("RGB", (width, height), (40, 40, 40))
    draw = ImageDraw.Draw(sheet)
    for r, (label, ref, presets) in enumerate(rows):
        box = crop_box(ref.mask if ref.mask is not None else np.ones(ref.halves.shape[1:3]), side)
        tiles = [(f"{label} reference", tone_mapped(ref.image)[box])]
        for name, rgba, error in presets:
            tiles.append((name, tone_mapped(rgba)[box]))
            tiles.append((f"{name} FLIP {float(np.mean(error)):.3f}", flip_colours(error[box]) / 255.0))
        y = gap + r * (side + label_h + gap)
        for t, (text, pixels) in enumerate(tiles):
            x = gap + t * (side + gap)
            draw.text((x + 2, y + 1), text, fill=(230, 230, 230))
            sheet.paste(Image.fromarray((np.clip(pixels, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)), (x, y + label_h))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        sheet.save(tmp, format="PNG")
    return path


def memory_growth(
    studio: Studio, quality: Quality, genotypes: Genotypes, *, size: int, threads: int | None,
    checkpoints: Sequence[int] = (50, 500),
) -> dict[str, Any]:
    """Resident memory after each checkpoint of consecutive renders (vases cycled)."""
    from vaserender.render.mitsuba import Renderer

    out: dict[str, Any] = {"size": size, "quality": quality.name}
    with Renderer(studio, quality, size=size, threads=threads) as r:
        done = 0
        for target in sorted(checkpoints):
            while done < target:
                r.render(genotypes, done % len(genotypes), orientation=("upright", "inverted")[done % 2], seed=done)
                done += 1
            out[f"rss_mb_after_{target}"] = round(rss_bytes() / 2**20, 1)
    lo, hi = min(checkpoints), max(checkpoints)
    out["growth_percent"] = round(100.0 * (out[f"rss_mb_after_{hi}"] / out[f"rss_mb_after_{lo}"] - 1.0), 2)
    return out


def run(
    *, size: int = 512, studios: Sequence[str] = ("catalogue",), vases: int = 20, seed: int = 0,
    references: int = 3, reference_spp: int = 4096, presets: Sequence[str] = ("draft", "standard", "fine", "final"),
    naive: bool = True, memory: Sequence[int] = (50, 500), memory_size: int | None = None,
    candidates: bool = False, threads: int | None = 2, cache_dir: Path | None = None,
    sheet: Path | None = None, contrast_vases: int = 0, contrast_size: int = 256,
    blender: str | None = None, blender_size: int = 256, blender_vases: int = 3,
    blender_reference_spp: int = 1024, progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run the benchmark on each of ``studios`` and return its JSON-ready report.

    Per studio (``report["studios"][name]``): the naive recipe and the presets side by
    side, their PSNR, ꟻLIP and contrast against the references, optionally the
    contrast over ``contrast_vases`` random viable vases at ``contrast_size`` with the
    standard preset, and the candidates. ``report["summary"]``: one row per studio and
    preset with the figures that decide survey grade. ``sheet``: where the crop sheet
    goes (one row per studio and reference vase). ``report["load"]``: the machine's
    load average before and after (the timings are only as steady as the machine).

    ``blender``: an interpreter with Blender's ``bpy``; adds Cycles on the first studio,
    timed and scored on ``blender_vases`` vases at ``blender_size``, next to our presets
    on the same vases (:mod:`vaserender.bench.cycles`).
    """
    from vaserender.render.mitsuba import check_backend

    say = progress or (lambda msg: None)
    versions = check_backend(threads)
    genotypes = sample(np.random.default_rng(seed), vases)
    report: dict[str, Any] = {
        "size": size, "vases": vases, "seed": seed, "threads": threads,
        "reference": {"spp": reference_spp, "sampler": "independent", "max_depth": 6, "vases": references},
        "software": versions, "machine": {"cpus": os.cpu_count(), "platform": platform.platform()},
        "load": {"before": [round(v, 2) for v in os.getloadavg()]},
        "studios": {}, "summary": [],
    }
    sheet_rows = []
    for studio in studios:
        the_studio = load_studio(studio)
        entry = report["studios"][studio] = {"reference": {"seconds": [], "noise_psnr_db": []}}
        with_naive = naive and the_studio.shaded  # a flat studio has no light transport to compare
        refs: dict[int, Reference] = {}
        for i in range(min(references, vases)):
            say(f"{studio}: reference {i + 1}/{references} ({reference_spp} spp)")
            t = time.perf_counter()
            refs[i] = reference_image(the_studio, genotypes, i, size=size, spp=reference_spp, threads=threads,
                                      cache_dir=cache_dir)
            entry["reference"]["seconds"].append(round(time.perf_counter() - t, 1))
            # The PSNR a noise-free image would score against this reference: the ceiling
            # of every measured PSNR below.
            entry["reference"]["noise_psnr_db"].append(psnr_db(refs[i].noise_mse))
        with tempfile.TemporaryDirectory(prefix="vaserender-bench-") as tmp:
            out_dir = Path(tmp)
            say(f"{studio}: naive recipe and presets {', '.join(presets)}, side by side in blocks")
            timed, recipes = side_by_side(the_studio, [load_quality(name) for name in presets], genotypes,
                                          size=size, threads=threads, out_dir=out_dir, references=refs,
                                          naive=with_naive, seed=seed)
            if with_naive:
                entry["naive"] = timed.pop("naive")
            entry["presets"] = timed
            if candidates and refs:
                base = load_quality("standard")
                few = genotypes[: max(len(refs), 2)]
                entry["candidates"] = {}
                for label, overrides in CANDIDATES:
                    say(f"{studio}: candidate {label}")
                    q = dataclasses.replace(base, name="candidate", **overrides)
                    entry["candidates"][label] = time_preset(the_studio, q, few, size=size, threads=threads,
                                                             out_dir=out_dir, references=refs)
        for i, ref in refs.items():
            sheet_rows.append((f"{studio} {i}", ref, [(name, recipes[name].images[i], recipes[name].flip[i])
                                                       for name in presets]))
        if with_naive:
            for preset in entry["presets"].values():
                preset["speedup_vs_naive"] = round(entry["naive"]["s_per_image"] / preset["s_per_image"], 2)
                if preset["psnr_mean_db"] is not None:
                    preset["psnr_gain_vs_naive_db"] = round(preset["psnr_mean_db"] - entry["naive"]["psnr_mean_db"], 2)
        if contrast_vases and the_studio.shaded:
            say(f"{studio}: contrast over {contrast_vases} viable vases at {contrast_size} px")
            survey = contrast_survey(the_studio, load_quality("standard"), vases=contrast_vases, size=contrast_size,
                                     threads=threads, seed=seed)
            survey.pop("per_image")
            entry["contrast"] = survey
        for name, preset in entry["presets"].items():
            report["summary"].append(_summary_row(studio, name, preset, size))
    if "catalogue" in report["studios"] and "standard" in report["studios"]["catalogue"]["presets"]:
        std = report["studios"]["catalogue"]["presets"]["standard"]
        report["targets"] = {
            "at": "512 px, 2 cores", "measured_at": f"{size} px, {threads} threads",
            "standard_s_per_image_at_most": 0.5, "psnr_noise_free_at_least_db": SURVEY_PSNR_DB,
            "flip_mean_at_most": SURVEY_FLIP,
            "met": bool(size == 512 and std["s_per_image"] <= 0.5
                        and (std["psnr_noise_free_mean_db"] or 0.0) >= SURVEY_PSNR_DB
                        and 0.0 <= std.get("flip_mean", 1.0) <= SURVEY_FLIP),
        }
    if sheet is not None and sheet_rows:
        report["sheet"] = str(crop_sheet(sheet_rows, sheet))
    if blender:
        first = load_studio(studios[0])
        report["blender"] = _blender_side_by_side(
            blender, first, genotypes[:blender_vases], presets, size=blender_size, threads=threads or 2,
            reference_spp=blender_reference_spp, cache_dir=cache_dir, say=say)
    if memory:
        say(f"memory: {max(memory)} consecutive renders")
        report["memory"] = memory_growth(load_studio(studios[0]), load_quality("standard"), genotypes,
                                         size=memory_size or size, threads=threads, checkpoints=memory)
    report["load"]["after"] = [round(v, 2) for v in os.getloadavg()]
    return report


def _summary_row(studio: str, preset: str, entry: dict[str, Any], size: int) -> dict[str, Any]:
    """The figures of one preset in one studio that decide survey grade, flat."""
    contrast = entry.get("contrast") or []
    row = {"studio": studio, "preset": preset, "size": size, "s_per_image": entry["s_per_image"],
           "psnr_noise_free_db": entry["psnr_noise_free_mean_db"], "flip_mean": entry.get("flip_mean"),
           "flip_p99": entry.get("flip_p99")}
    if contrast:
        row["step_median_min"] = min(c["step_median"] for c in contrast)
        row["step_p10_min"] = min(c["step_p10"] for c in contrast)
    return row


def _blender_side_by_side(
    python: str, studio: Studio, genotypes: Genotypes, presets: Sequence[str], *, size: int, threads: int,
    reference_spp: int, cache_dir: Path | None, say: Callable[[str], None],
) -> dict[str, Any]:
    """Cycles against our presets on the same vases, size and threads, each against its own reference."""
    standard = load_quality("standard")
    say(f"Cycles: {len(genotypes)} vases at {size} px, reference {reference_spp} spp")
    theirs = cycles.compare(python, studio, genotypes, standard, size=size, threads=threads,
                            reference_spp=reference_spp)
    refs = {}
    for i in range(len(genotypes)):
        say(f"vaserender reference {i + 1}/{len(genotypes)} at {size} px")
        refs[i] = reference_image(studio, genotypes, i, size=size, spp=4096, threads=threads, cache_dir=cache_dir)
    ours = {}
    with tempfile.TemporaryDirectory(prefix="vaserender-bench-") as tmp:
        for name in presets:
            ours[name] = time_preset(studio, load_quality(name), genotypes, size=size, threads=threads,
                                     out_dir=Path(tmp), references=refs)
    return {"cycles": theirs, "vaserender": ours, "reference_spp": 4096,
            "lead": cycles.lead(ours, theirs["runs"])}


__all__ = ["CANDIDATES", "REFERENCE_SEGMENTS", "REFERENCE_SUBDIVISIONS", "check_reference_spp", "contrast_survey",
           "crop_box", "crop_sheet", "default_cache_dir", "flip_colours", "side_by_side", "memory_growth",
           "reference_image", "rss_bytes", "run", "time_preset"]
