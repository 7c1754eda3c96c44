"""Reference statistics of tiny renders, checked by ``tests/test_render.py``.

Regenerate them (after a deliberate change of a studio, preset or the renderer) with::

    .venv/bin/python -m vaserender.cli.render_refs            # writes tests/data/render_reference.json
    .venv/bin/python -m vaserender.cli.render_refs --check    # prints the drift, writes nothing
    .venv/bin/python -m vaserender.cli.render_refs --denoise  # also the converged picture of DENOISE_CASE

The statistics (per-channel means of the tone-mapped image, mean alpha, the vase's
pixel area) are compared with tolerances, never bit for bit: they survive a new
Mitsuba or a different CPU, a wrong camera, light or material does not.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import click
import numpy as np

#: In the source checkout (this is a developer command: an installed wheel has no tests/).
REFERENCE_FILE = Path(__file__).resolve().parents[2] / "tests" / "data" / "render_reference.json"
#: Tiny renders: (studio, vase index, orientation). Vases from ``sample(default_rng(GENOTYPE_SEED), 2)``.
CASES = [
    ("catalogue", 0, "upright"),
    ("catalogue", 1, "inverted"),
    ("thesis", 0, "inverted"),
    ("thesis", 1, "upright"),
    ("silhouette", 0, "upright"),
    ("silhouette", 1, "inverted"),
]
GENOTYPE_SEED = 20240601
SIZE = 48
QUALITY = "draft"
SEED = 7
#: The denoising regression: a converged picture (sRGB PNG) of one small catalogue
#: image, against which ``tests/test_render.py`` scores the preset's denoised image
#: with ꟻLIP. (studio, vase index, size, reference spp, preset, render seed).
DENOISE_FILE = REFERENCE_FILE.with_name("denoise_reference_catalogue_128.png")
DENOISE_CASE = ("catalogue", 0, 128, 4096, "standard", 11)
#: Tolerances: absolute on tone-mapped means in [0, 1]; relative on the vase's pixel area.
MEAN_TOLERANCE = 0.02
AREA_TOLERANCE = 0.03


def case_genotypes():
    from vaserender.core.genotype import sample

    return sample(np.random.default_rng(GENOTYPE_SEED), 2)


def image_stats(image: Any) -> dict[str, Any]:
    """Statistics of a rendered image with AOVs: tone-mapped channel means, alpha, area."""
    from vaserender.render.mitsuba import tone_mapped

    rgb = tone_mapped(image.rgba)
    return {
        "mean_rgb": [round(float(v), 5) for v in rgb.reshape(-1, 3).mean(axis=0)],
        "mean_alpha": round(float(image.rgba[..., 3].mean()), 5),
        "mask_area": round(float(image.aovs["mask"].sum()), 3),
    }


def compute() -> dict[str, Any]:
    from vaserender.render.mitsuba import Renderer
    from vaserender.render.studio import load_quality, load_studio

    genotypes = case_genotypes()
    quality = load_quality(QUALITY)
    out: dict[str, Any] = {}
    renderers: dict[str, Renderer] = {}
    versions: dict[str, str] = {}
    for studio, index, orientation in CASES:
        if studio not in renderers:
            renderers[studio] = Renderer(load_studio(studio), quality, size=SIZE, threads=2)
        r = renderers[studio]
        versions = r.versions
        img = r.render(genotypes, index, orientation=orientation, seed=SEED, aovs=True)
        out[f"{studio}/{index}/{orientation}"] = image_stats(img)
    for r in renderers.values():
        r.close()
    return {
        "size": SIZE, "quality": QUALITY, "seed": SEED, "genotype_seed": GENOTYPE_SEED,
        "software": versions, "cases": out,
    }


def denoise_reference() -> np.ndarray:
    """``(h, w, 3)`` uint8: the converged sRGB picture of :data:`DENOISE_CASE`."""
    from vaserender.bench.render import reference_image
    from vaserender.render.images import to_srgb8
    from vaserender.render.studio import load_studio

    studio, index, size, spp, _, _ = DENOISE_CASE
    ref = reference_image(load_studio(studio), case_genotypes(), index, size=size, spp=spp, threads=2)
    return to_srgb8(ref.image)[..., :3]


def compare(reference: dict[str, Any], stats: dict[str, Any]) -> list[str]:
    """Human-readable differences beyond tolerance (empty when all match)."""
    problems = []
    for key, ref in reference.items():
        got = stats[key]
        for c, (a, b) in enumerate(zip(got["mean_rgb"], ref["mean_rgb"])):
            if abs(a - b) > MEAN_TOLERANCE:
                problems.append(f"{key}: mean channel {c} is {a:.4f}, reference {b:.4f}")
        if abs(got["mean_alpha"] - ref["mean_alpha"]) > MEAN_TOLERANCE:
            problems.append(f"{key}: mean alpha {got['mean_alpha']:.4f}, reference {ref['mean_alpha']:.4f}")
        if abs(got["mask_area"] - ref["mask_area"]) > AREA_TOLERANCE * max(ref["mask_area"], 1.0):
            problems.append(f"{key}: mask area {got['mask_area']:.1f} px, reference {ref['mask_area']:.1f} px")
    return problems


@click.command()
@click.option("--output", type=click.Path(dir_okay=False, path_type=Path), default=REFERENCE_FILE,
              show_default=True, help="Where to write the reference statistics.")
@click.option("--check", is_flag=True, help="Compare with the stored file instead of writing it.")
@click.option("--denoise", is_flag=True,
              help=f"Also render the converged picture of the denoising regression ({DENOISE_FILE.name}).")
def main(output: Path, check: bool, denoise: bool) -> None:
    """Regenerate (or check) the reference statistics of the tiny test renders."""
    from vaserender.io import write_json

    if output == REFERENCE_FILE and not REFERENCE_FILE.parent.is_dir():
        raise click.ClickException(f"{REFERENCE_FILE.parent} does not exist: render_refs maintains the test "
                                   "references of a source checkout; run it from one (or pass --output)")
    if check and not output.is_file():
        raise click.ClickException(f"{output}: no such file")
    data = compute()
    if check:
        ref = json.loads(output.read_text())
        problems = compare(ref["cases"], data["cases"])
        click.echo("\n".join(problems) if problems else "all render statistics within tolerance")
        sys.exit(1 if problems else 0)
    write_json(output, data)
    click.echo(f"wrote {len(data['cases'])} reference statistics to {output}")
    if denoise:
        from PIL import Image

        Image.fromarray(denoise_reference()).save(DENOISE_FILE, format="PNG")
        click.echo(f"wrote the denoising reference to {DENOISE_FILE}")


if __name__ == "__main__":
    main()
