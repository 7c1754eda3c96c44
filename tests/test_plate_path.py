"""The plate path tracer (vaserender.render.plate_path) and its image helpers.

The rule for camera samples on the backdrop is checked against Mitsuba's own path
tracer on the same scene: tiny images, many samples, region means compared with
tolerances (never bit-exact).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from vaserender.core.genotype import sample
from vaserender.render.studio import load_quality, load_studio


# --------------------------------------------------------------------------- pure helpers


def test_resize_linear_keeps_constants_and_ramps():
    from vaserender.render.mitsuba import resize_linear

    flat = np.full((8, 8, 3), 0.25, np.float32)
    assert np.allclose(resize_linear(flat, 32), 0.25)
    # A ramp sampled at pixel centres comes back as the ramp at the new centres.
    centres = (np.arange(8) + 0.5) / 8
    ramp = np.repeat(np.repeat(centres[None, :, None], 8, 0), 1, 2).astype(np.float32)
    up = resize_linear(ramp, 32)[..., 0]
    new = (np.arange(32) + 0.5) / 32
    inner = (new > centres[0]) & (new < centres[-1])
    assert np.allclose(up[5, inner], new[inner], atol=1e-6)
    assert np.allclose(up[:, 0], centres[0]) and np.allclose(up[:, -1], centres[-1])  # edges held
    assert np.array_equal(resize_linear(ramp, 8), ramp) and resize_linear(flat, (16, 4)).shape == (16, 4, 3)


def test_smooth_over_averages_over_the_samples_that_carry_the_quantity():
    from vaserender.render.mitsuba import smooth_over

    rng = np.random.default_rng(3)
    share = np.zeros((64, 64), np.float32)
    share[:, 32:] = rng.uniform(0.25, 1.0, (64, 32))
    per_sample = 0.4
    values = (share * per_sample)[..., None].repeat(3, -1)
    out = smooth_over(values, share, sigma=4.0)
    # Where samples carry it, each keeps its per-sample value times its share; where
    # none do, nothing leaks in from the other half.
    assert np.allclose(out[:, 32:], values[:, 32:], rtol=1e-4, atol=1e-6)
    assert np.all(out[:, :32] == 0.0)
    # Spikes are spread, and what they carry is kept.
    spiky = np.zeros((64, 64, 3), np.float32)
    spiky[20, 40] = 1.0
    full = np.ones((64, 64), np.float32)
    smoothed = smooth_over(spiky, full, sigma=4.0)
    assert smoothed.max() < 0.05 and smoothed.sum() == pytest.approx(3.0, rel=0.05)


def test_vase_bounds_hold_every_vertex():
    from vaserender.render.mitsuba import vase_bounds, vase_mesh

    genotypes = sample(np.random.default_rng(5), 3)
    for i in range(3):
        for orientation in ("upright", "inverted"):
            v = vase_mesh(genotypes, i, orientation=orientation, segments=32, subdivisions=2).vertices
            radius, z0, z1 = vase_bounds(v)
            assert np.all(np.hypot(v[:, 0], v[:, 1]) < radius)
            assert z0 < v[:, 2].min() and v[:, 2].max() < z1
            assert radius < np.hypot(v[:, 0], v[:, 1]).max() * 1.01 + 1e-3


# --------------------------------------------------------------------------- renders


def test_crosses_the_vase_cylinder():
    from vaserender.render.mitsuba import check_backend

    check_backend(2)
    import drjit as dr
    import mitsuba as mi

    from vaserender.render import plate_path

    plate_path.register(mi, dr)
    bounds = (mi.Float(1.0), mi.Float(0.0), mi.Float(5.0))
    # Origins and directions: through the middle; passing beside; above it; a segment
    # that stops short; straight down inside; straight down outside.
    o = mi.Point3f([-5, -5, -5, -5, 0.5, 2.0], [0, 1.5, 0, 0, 0, 0], [2, 2, 6, 2, 9, 9])
    d = mi.Vector3f([1, 1, 1, 1, 0, 0], [0, 0, 0, 0, 0, 0], [0, 0, 0, 0, -1, -1])
    t_max = mi.Float([dr.inf, dr.inf, dr.inf, 3.0, dr.inf, dr.inf])
    hit = plate_path.crosses(o, d, t_max, bounds)
    assert list(np.asarray(hit)) == [True, False, False, False, True, False]


def _region_means(image: np.ndarray, mask: np.ndarray) -> dict[str, float]:
    """Mean linear luminance of the vase, of the floor next to it and of the rest."""
    lum = image[..., :3] @ np.array([0.2126, 0.7152, 0.0722])
    h = mask.shape[0]
    ys, xs = np.nonzero(mask > 0.5)
    near = np.zeros_like(mask, bool)
    near[ys.max() - h // 12: min(ys.max() + h // 6, h), max(xs.min() - h // 6, 0): xs.max() + h // 6] = True
    near &= mask == 0
    rest = (mask == 0) & ~near
    return {"vase": float(lum[mask > 0.99].mean()), "floor near the vase": float(lum[near].mean()),
            "backdrop": float(lum[rest].mean())}


def test_the_backdrop_rule_agrees_with_mitsubas_path_tracer():
    """Plate, shadow and bounce together give the light of a full path: the vase, the
    floor beside it (its shadow and the light it throws back) and the rest of the
    backdrop agree with Mitsuba's ``path`` integrator at 256 spp. Measured: +0.1 %,
    +0.8 % and +0.2 % (what is left out, the vase's occlusion of the sweep's bounce
    light, makes the plate a little bright). Without the bounce the floor reads -6.5 %
    and the backdrop -1.5 %; without the shadow +24 % and +3.1 %; with the bounce's
    paths cut at the backdrop after the vase, -1.2 %.
    """
    from vaserender.render.mitsuba import Renderer

    studio = load_studio("catalogue")
    vases = sample(np.random.default_rng(7), 2)
    base = dataclasses.replace(load_quality("standard"), denoise="none", sampler="independent", spp=256,
                               outline_spp=0)
    means = {}
    for light in ("traced", "plate"):
        with Renderer(studio, dataclasses.replace(base, backdrop_light=light), size=48, threads=2) as r:
            assert r.plate == (light == "plate")
            image = r.render(vases, 1, seed=2, aovs=True)
            means[light] = _region_means(image.rgba, image.aovs["mask"])
    tolerance = {"vase": 0.01, "floor near the vase": 0.011, "backdrop": 0.006}
    for region, traced in means["traced"].items():
        assert means["plate"][region] == pytest.approx(traced, rel=tolerance[region]), region


def test_the_plate_is_the_empty_studio(catalogue_plate):
    """The plate matches the empty studio traced by Mitsuba's path integrator."""
    from vaserender.render.mitsuba import MeshArrays, Renderer

    base = dataclasses.replace(load_quality("standard"), denoise="none", sampler="independent", spp=256,
                               backdrop_light="traced", rr_depth=5)
    empty = MeshArrays(vertices=np.array([[0, 0, -50], [1e-4, 0, -50], [0, 1e-4, -50]], np.float32),
                       normals=np.array([[0, 0, 1]] * 3, np.float32), faces=np.array([[0, 1, 2]], np.uint32))
    with Renderer(load_studio("catalogue"), base, size=32, threads=2) as r:
        traced = r.render_arrays(empty, seed=4).rgba[..., :3] / 2.0 ** r.studio.exposure
    plate = catalogue_plate.plate_image()
    assert plate.shape == (32, 32, 3)
    assert plate.mean() == pytest.approx(traced.mean(), rel=0.01)
    # Top, middle and bottom thirds: the wall, the sweep and the floor.
    for rows in (slice(0, 10), slice(10, 22), slice(22, 32)):
        assert plate[rows].mean() == pytest.approx(traced[rows].mean(), rel=0.02)


@pytest.fixture(scope="module")
def catalogue_plate():
    from vaserender.render.mitsuba import Renderer

    with Renderer(load_studio("catalogue"), load_quality("standard"), size=32, threads=2) as r:
        yield r


def _film_before_and_after_the_outline_pass(r) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The plate path tracer's raw film of one vase, the same after the outline pass, and
    the pixels that pass chose."""
    import mitsuba as mi

    from vaserender.render.mitsuba import vase_bounds, vase_mesh

    q = r.quality
    arrays = vase_mesh(sample(np.random.default_rng(2), 1), 0, segments=q.segments, subdivisions=q.subdivisions)
    r._set_mesh(r._params, arrays)
    r._scene.integrator().set_bounds(*vase_bounds(arrays.vertices))
    out = np.array(mi.render(r._scene, seed=1), dtype=np.float32)
    refined = out.copy()
    chosen = r._refine_outline(refined, 1)
    return out, refined, chosen


def _within(mask: np.ndarray, px: int) -> np.ndarray:
    from scipy.ndimage import binary_dilation

    return binary_dilation(mask, structure=np.ones((3, 3), bool), iterations=px)


def _coverage_steps(side: np.ndarray) -> np.ndarray:
    """Pixels whose samples split on ``side`` (a per-pixel share in [0, 1]) or whose
    neighbour's share is on the other side of one half."""
    steps = (side > 0) & (side < 1)
    steps[:, 1:] |= np.abs(np.diff(side, axis=1)) > 0.5
    steps[1:] |= np.abs(np.diff(side, axis=0)) > 0.5
    return steps


def test_the_outline_pass_touches_the_outline_only(catalogue_plate):
    """Extra samples go to the pixels whose samples disagree (vase and backdrop, or
    faces turned apart), at and next to them; every other pixel is left as it was."""
    r = catalogue_plate
    assert r.plate and r.quality.outline_spp > 0
    out, refined, chosen = _film_before_and_after_the_outline_pass(r)
    changed = np.any(refined != out, axis=-1)
    assert not np.any(changed & ~chosen)
    assert np.all(out[..., 3] == 1.0)  # the sweep fills the frame
    split = (out[..., 4] > 0) & (out[..., 4] < 1)
    turned = np.linalg.norm(out[..., 11:14], axis=-1) < 0.95
    assert split.any() and changed[split | turned].all()
    assert not np.any(chosen & ~_within(_coverage_steps(out[..., 4]) | turned, 2))
    assert chosen.sum() < 0.5 * chosen.size
    # A share of backdrop samples stays a share.
    assert np.all((refined[..., 4] >= 0) & (refined[..., 4] <= 1))


def test_settings_record_how_the_backdrop_was_lit():
    from vaserender.render.mitsuba import Renderer

    standard = load_quality("standard")
    assert standard.backdrop_light == "plate"
    with Renderer(load_studio("catalogue"), standard, size=16, threads=2) as r:
        assert r.settings()["backdrop_light"] == "plate"
        assert r.settings()["outline_spp"] == standard.outline_spp
    # A plain backdrop has no geometry to take the rule (and no plate), but the same
    # path tracer samples every light and refines the outline.
    with Renderer(load_studio("thesis"), standard, size=16, threads=2) as r:
        assert r.plate_path and not r.plate
        assert r.settings()["backdrop_light"] == "plate" and r.settings()["outline_spp"] == standard.outline_spp
    # Mitsuba's own path tracer, as the references use it.
    traced = dataclasses.replace(standard, backdrop_light="traced")
    with Renderer(load_studio("catalogue"), traced, size=16, threads=2) as r:
        assert not r.plate_path and not r.plate
        assert r.settings()["backdrop_light"] == "traced" and r.settings()["outline_spp"] == 0


def test_on_a_plain_backdrop_the_outline_pass_leaves_the_background_alone():
    """Rays that miss everything have no normal: only the vase's edge is refined."""
    from vaserender.render.mitsuba import Renderer

    with Renderer(load_studio("thesis"), load_quality("standard"), size=32, threads=2) as r:
        out, refined, chosen = _film_before_and_after_the_outline_pass(r)
    changed = np.any(refined != out, axis=-1)
    assert not np.any(changed & ~chosen)
    hit = out[..., 3]
    edge = (hit > 0) & (hit < 1)
    assert edge.any() and changed[edge].all()
    turned = (hit == 1) & (np.linalg.norm(out[..., 11:14], axis=-1) < 0.95)
    assert not np.any(chosen & ~_within(_coverage_steps(hit) | turned, 2))
    # Rays that miss have no normal, yet the empty background is not refined.
    assert not np.any(chosen & ~_within(hit > 0, 2))
