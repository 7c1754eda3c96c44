"""The render benchmark: its report, the reference noise estimate, the Cycles scene set-up."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from vaserender.bench.cycles import blender_camera, mitsuba_look_at
from vaserender.bench.metrics import Reference
from vaserender.cli import main

ROOT = Path(__file__).resolve().parents[1]


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_reference_noise_estimate_recovers_known_noise():
    rng = np.random.default_rng(3)
    clean = np.full((2, 128, 128, 4), 0.3, np.float32)
    sigma = 0.01  # per half, in linear units
    halves = clean + rng.normal(0.0, sigma, clean.shape).astype(np.float32)
    halves[..., 3] = 1.0  # opaque
    ref = Reference(halves=halves)
    from vaserender.render.mitsuba import tone_mapped

    probe = np.ones((2, 1, 4))
    probe[0, 0, :3], probe[1, 0, :3] = 0.3 + 1e-4, 0.3 - 1e-4
    step = tone_mapped(probe)[0] - tone_mapped(probe)[1]
    slope = float(step[0, 0]) / 2e-4
    # The mean of two halves has variance sigma^2 / 2, seen through the tone curve.
    expected = (slope * sigma) ** 2 / 2.0
    assert ref.noise_mse == pytest.approx(expected, rel=0.05)
    assert np.allclose(ref.image, halves.mean(axis=0))


def test_bench_render_reports_ratios_and_noise_free_psnr(tmp_path):
    sheet = tmp_path / "sheet.png"
    res = run("bench", "render", "--size", 24, "--vases", 3, "--references", 1, "--reference-spp", 128,
              "--presets", "draft,standard", "--memory", "3,6", "--no-cache", "--studio", "catalogue,silhouette",
              "--sheet", sheet, "--contrast", 2, "--contrast-size", 32)
    assert res.exit_code == 0, res.output
    report = json.loads(res.output[res.output.index("{"):])
    catalogue = report["studios"]["catalogue"]
    assert len(catalogue["reference"]["noise_psnr_db"]) == 1
    ceiling = catalogue["reference"]["noise_psnr_db"][0]
    for name in ("naive", "draft", "standard"):
        entry = catalogue["naive"] if name == "naive" else catalogue["presets"][name]
        assert entry["s_per_image"] > 0 and len(entry["psnr_db"]) == 1
        # Against a noisy reference every measured PSNR is below the reference's own ceiling,
        # and taking the reference's noise out can only raise it.
        assert entry["psnr_mean_db"] < ceiling
        # The noise-free PSNR is the measured error minus the reference's own noise.
        mse, noise = 10 ** (-entry["psnr_db"][0] / 10), 10 ** (-ceiling / 10)
        assert entry["psnr_noise_free_db"][0] == pytest.approx(-10 * np.log10(mse - noise), abs=0.1)
        assert 0.0 < entry["flip_mean"] <= entry["flip_p99"] <= 1.0
        assert 0.0 <= entry["contrast"][0]["step_p10"] <= entry["contrast"][0]["step_median"] <= 1.0
    assert catalogue["presets"]["standard"]["speedup_vs_naive"] > 0
    assert "naive" not in report["studios"]["silhouette"]  # a flat studio has nothing to path-trace
    assert {(row["studio"], row["preset"]) for row in report["summary"]} == {
        (s, p) for s in ("catalogue", "silhouette") for p in ("draft", "standard")}
    assert catalogue["contrast"]["vases"] == 2 and "contrast" not in report["studios"]["silhouette"]
    assert report["targets"]["met"] is False  # measured at 24 px, the targets are for 512 px
    assert set(report["memory"]) >= {"rss_mb_after_3", "rss_mb_after_6", "growth_percent"}
    from PIL import Image

    # One row per studio's reference vase: the reference, then each preset and its FLIP map.
    with Image.open(sheet) as im:
        assert im.width > 5 * 24 and im.height > 2 * 24


def test_bench_render_refuses_a_python_without_bpy(tmp_path):
    res = run("bench", "render", "--size", 16, "--vases", 2, "--blender", tmp_path / "no-python")
    assert res.exit_code != 0
    assert "--blender" in res.output and "make blender" in res.output


def test_bench_render_refuses_bad_input_before_rendering(tmp_path):
    res = run("bench", "render", "--size", 16, "--vases", 2, "--studio", "thesis", "--blender", tmp_path / "py")
    assert res.exit_code != 0 and "cyclorama backdrop" in res.output and "{" not in res.output
    res = run("bench", "render", "--size", 16, "--vases", 2, "--reference-spp", 200)
    assert res.exit_code != 0 and "multiple of 128" in res.output


def test_camera_matrices_look_at_the_target():
    origin, target = np.array([3.0, -20.0, 6.0]), np.array([0.0, 0.0, 2.5])
    d = (target - origin) / np.linalg.norm(target - origin)
    m = mitsuba_look_at(origin, target, (0, 0, 1))
    b = blender_camera(origin, target)
    for mat in (m, b):
        r = mat[:3, :3]
        assert np.allclose(r.T @ r, np.eye(3), atol=1e-12) and np.allclose(mat[:3, 3], origin)
    assert np.allclose(m[:3, 2], d) and np.allclose(-b[:3, 2], d)  # Mitsuba looks along +z, Blender along -z
    assert b[2, 1] > 0 and m[2, 1] > 0  # both keep world up as image up
    assert np.allclose(b[:3, 0], -m[:3, 0])  # Mitsuba's x points left, Blender's right


def _blender_python() -> str | None:
    path = os.environ.get("VASERENDER_BLENDER_PYTHON") or str(ROOT / ".venv-blender" / "bin" / "python")
    return path if Path(path).is_file() else None


@pytest.mark.skipif(_blender_python() is None, reason="no Blender environment (`make blender`)")
def test_cycles_renders_the_same_studio_picture(tmp_path):
    from vaserender.bench.cycles import cycles_job, run_cycles
    from vaserender.core.genotype import sample
    from vaserender.render.mitsuba import Renderer, psnr, tone_mapped
    from vaserender.render.studio import load_quality, load_studio

    studio, quality = load_studio("catalogue"), load_quality("final")
    vases = sample(np.random.default_rng(4), 1)
    job = cycles_job(studio, vases, quality, size=32, threads=2, out_dir=tmp_path,
                     runs=[{"label": "c", "samples": 256, "denoise": False, "max_bounces": 4, "seed": 0}])
    result = run_cycles(_blender_python(), job, tmp_path)
    assert len(result["runs"]["c"]["seconds"]) == 1
    cycles = np.load(tmp_path / "c_0.npy") * np.float32(2.0 ** studio.exposure)
    with Renderer(studio, quality, size=32, threads=2) as r:
        ours = r.render(vases, 0, seed=0).rgba[..., :3]
    # Different glossy models, same scene: a wrong camera, a missing light or a
    # backdrop facing away would move the mean or the picture far more than this.
    assert np.allclose(cycles.mean(axis=(0, 1)), ours.mean(axis=(0, 1)), rtol=0.1)
    assert psnr(tone_mapped(cycles), tone_mapped(ours)) > 25.0


def test_outline_step_is_the_local_luminance_step_across_the_silhouette():
    from vaserender.bench.metrics import contrast_summary, outline_steps, srgb_luminance

    yy, xx = np.mgrid[:96, :96]
    mask = ((xx - 48) ** 2 + (yy - 48) ** 2 < 30 ** 2).astype(np.float32)
    image = np.zeros((96, 96, 3))
    image[mask > 0.5] = 0.8  # a grey vase
    image[(mask < 0.5) & (xx < 48)] = 0.3  # the ground: a step of 0.5 on the left half
    image[(mask < 0.5) & (xx >= 48)] = 0.7  # and of 0.1 on the right half
    assert np.allclose(srgb_luminance(image), image[..., 0])  # grey: luminance is the value
    steps = outline_steps(image, mask)
    assert len(steps) > 150  # one per outline pixel of a 30 px disc
    # Locally along the outline: the two halves keep their own steps (a global mean would not).
    assert np.mean(np.isclose(steps, 0.5)) > 0.4 and np.mean(np.isclose(steps, 0.1)) > 0.4
    summary = contrast_summary(steps)
    assert summary["step_p10"] == pytest.approx(0.1, abs=1e-6)
    # Only the bands a couple of pixels either side count: far-away pixels do not.
    image[(mask < 0.5) & ((xx - 48) ** 2 + (yy - 48) ** 2 > 36 ** 2)] = 0.0
    assert np.allclose(outline_steps(image, mask), steps)
    # No outline, no step.
    assert len(outline_steps(image, np.zeros((96, 96)))) == 0
