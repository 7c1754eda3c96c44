"""The plate path tracer: Mitsuba's path tracer, with a cheap rule for the backdrop.

In a cyclorama studio the backdrop fills most of the frame, and Mitsuba's ``path``
integrator pays a whole path for every camera sample that lands on it. Yet what a
vase changes about the backdrop is little: its shadow, and the light it throws back.
So the empty studio is rendered once, clean, as the **plate** (at most
``PLATE_SIZE`` px, interpolated: it is smooth), and a camera sample on the backdrop
(``backdrop_light = "plate"``):

* takes the plate's light (added per pixel, in proportion to such samples: the
  ``far`` channel);
* subtracts the vase's shadow: for each light it draws a point, and only if the
  segment to it passes the vase's bounding cylinder does it trace the segment, taking
  off that light's share when the vase is the first thing in the way;
* adds the light the vase throws back: its BSDF ray goes on only if it can reach the
  vase, and counts only if it does hit it (a full path from there).

Every other camera sample is Mitsuba's path tracer (same Russian roulette and MIS),
except that its first vertex samples every light (one shadow ray each) instead of
choosing one, which was the largest part of the noise. The denoiser's albedo and
normal guides come from the camera hits (channels ``albedo.*``, ``normal.*``).

What the rule leaves out is the vase's occlusion of the backdrop's indirect light, a
fraction of the 3 % that indirect light makes of the catalogue sweep; the benchmark
measures the result against references traced in full with ``path``.

:func:`register` builds the integrator for the active variant; ``vaserender.render.
mitsuba`` calls it with its Mitsuba and Dr.Jit modules.
"""

from __future__ import annotations

from typing import Any

PLUGIN = "vaserender_plate"
#: The plate's side (px) at most, its samples per pixel (independent sampler) and seed.
PLATE_SIZE = 128
PLATE_SPP = 256
PLATE_SEED = 0x5EED
#: Film channels after R, G, B, A.
AOVS = ("far", "bounce.R", "bounce.G", "bounce.B", "albedo.R", "albedo.G", "albedo.B",
        "normal.X", "normal.Y", "normal.Z")

_registered: dict[str, Any] = {}
# Set by register(): Dr.Jit rewrites the traced method below, which then sees module globals only.
mi: Any = None
dr: Any = None


def mis_weight(a: Any, b: Any) -> Any:
    """The power heuristic for a sample drawn with pdf ``a`` against one of pdf ``b``."""
    a2, b2 = dr.square(a), dr.square(b)
    w = a2 / (a2 + b2)
    return dr.select(dr.isfinite(w), w, 0.0)


def crosses(o: Any, d: Any, t_max: Any, bounds: tuple[Any, Any, Any]) -> Any:
    """Whether ``o + t d`` for ``0 <= t <= t_max`` passes through the upright cylinder
    ``bounds = (radius, z0, z1)`` about the z axis (``d`` need not be normalised)."""
    radius, z0, z1 = bounds
    a = d.x * d.x + d.y * d.y
    b = o.x * d.x + o.y * d.y
    c = o.x * o.x + o.y * o.y - radius * radius
    disc = b * b - a * c
    root = dr.safe_sqrt(disc)
    slanted = a > 1e-12
    inv_a = dr.rcp(dr.maximum(a, 1e-12))
    inside = c <= 0.0
    t0 = dr.select(slanted, (-b - root) * inv_a, dr.select(inside, -dr.inf, dr.inf))
    t1 = dr.select(slanted, (-b + root) * inv_a, dr.select(inside, dr.inf, -dr.inf))
    inv_dz = dr.rcp(d.z)
    s0, s1 = (z0 - o.z) * inv_dz, (z1 - o.z) * inv_dz
    lo = dr.maximum(dr.maximum(t0, dr.minimum(s0, s1)), 0.0)
    hi = dr.minimum(dr.minimum(t1, dr.maximum(s0, s1)), t_max)
    return (disc >= 0.0) & (lo <= hi)


def register(mi_module: Any, dr_module: Any) -> None:
    """Register the ``vaserender_plate`` integrator with Mitsuba (once per process)."""
    global mi, dr
    if PLUGIN in _registered:
        return
    mi, dr = mi_module, dr_module

    class PlatePath(mi.SamplingIntegrator):
        """Properties: ``max_depth`` and ``rr_depth`` (as ``path``); ``backdrop_rule``
        (default true; false renders the plate: the empty studio, every camera sample
        traced). Set per vase: ``vase`` (its ShapePtr) and :meth:`set_bounds`."""

        def __init__(self, props: Any):
            super().__init__(props)
            self.max_depth = props.get("max_depth", 6)
            self.rr_depth = props.get("rr_depth", 5)
            self.rule = props.get("backdrop_rule", True)
            self.vase = None
            self.set_bounds(0.0, 0.0, 0.0)

        def set_bounds(self, radius: float, z0: float, z1: float) -> None:
            """The vase's bounding cylinder (model units); opaque, so a new vase changes a
            buffer and not the kernel."""
            self.bounds = tuple(dr.opaque(mi.Float, float(v)) for v in (radius, z0, z1))

        def aov_names(self) -> list[str]:
            return list(AOVS)

        @dr.syntax
        def sample(self, scene: Any, sampler: Any, ray: Any, medium: Any = None, active: Any = True) -> Any:
            ctx = mi.BSDFContext()
            # What the BSDFs read; RayFlags.All would add normal derivatives.
            shading = mi.RayFlags.UV | mi.RayFlags.dPdUV | mi.RayFlags.ShadingFrame
            ray = mi.Ray3f(ray)
            active = mi.Bool(active)
            vase, bounds = self.vase, self.bounds

            pi = scene.ray_intersect_preliminary(ray, coherent=True, active=active)
            # Area lights are hidden from the camera: look through them.
            through = active & pi.is_valid() & (pi.shape.emitter() != None)  # noqa: E711 - a pointer test
            behind = pi.compute_surface_interaction(ray, mi.RayFlags.Minimal, through).spawn_ray(ray.d)
            ray[through] = behind
            pi[through] = scene.ray_intersect_preliminary(behind, coherent=True, active=through)
            valid = active & pi.is_valid()

            # ---- the camera hit: guides, every light, and the backdrop rule
            si = pi.compute_surface_interaction(ray, shading, valid)
            bsdf = si.bsdf(ray)
            albedo = dr.select(valid, bsdf.eval_diffuse_reflectance(si, valid), 0.0)
            normal = dr.select(valid, si.sh_frame.n, 0.0)
            far = valid & (si.shape != vase) if self.rule else mi.Bool(False)
            result = mi.Spectrum(0.0)
            bounce = mi.Spectrum(0.0)   # what backdrop samples get back from the vase
            lit = valid & mi.has_flag(bsdf.flags(), mi.BSDFFlags.Smooth) & (self.max_depth > 1)
            for emitter in scene.emitters():
                ds, em_weight = emitter.sample_direction(si, sampler.next_2d(), lit)
                drawn = lit & (ds.pdf != 0.0)
                value, pdf = bsdf.eval_pdf(ctx, si, si.to_local(ds.d), drawn)
                share = value * em_weight
                # On the vase: a shadow ray. On the backdrop: the plate has this light
                # already, so only a segment that may meet the vase is traced.
                unseen = scene.ray_test(si.spawn_ray_to(ds.p), drawn & ~far)
                result += dr.select(drawn & ~far & ~unseen,
                                    share * dr.select(ds.delta, 1.0, mis_weight(ds.pdf, pdf)), 0.0)
                near = drawn & far & crosses(si.p, ds.p - si.p, 1.0, bounds)
                blocker = scene.ray_intersect_preliminary(si.spawn_ray_to(ds.p), coherent=False, active=near)
                result -= dr.select(near & blocker.is_valid() & (blocker.shape == vase), share, 0.0)

            # ---- the path from the camera hit on, as Mitsuba's path tracer
            bs, weight = bsdf.sample(ctx, si, sampler.next_1d(), sampler.next_2d(), valid & (self.max_depth > 1))
            ray = si.spawn_ray(si.to_world(bs.wo))
            throughput = mi.Spectrum(weight)
            eta = mi.Float(bs.eta)
            prev_si = mi.Interaction3f(si)
            prev_pdf = mi.Float(bs.pdf)
            prev_delta = mi.has_flag(bs.sampled_type, mi.BSDFFlags.Delta)
            depth = mi.UInt32(1)
            peak = dr.max(throughput)
            active = valid & (self.max_depth > 1) & (peak != 0.0)
            if dr.hint(self.rr_depth <= 1, mode="scalar"):
                rr_prob = dr.minimum(peak * dr.square(eta), 0.95)
                throughput *= dr.rcp(rr_prob)
                active &= sampler.next_1d() < rr_prob
            active &= ~far | crosses(ray.o, ray.d, dr.inf, bounds)
            pi = scene.ray_intersect_preliminary(ray, coherent=False, active=active)

            while dr.hint(active, label="vaserender plate path"):
                si = pi.compute_surface_interaction(ray, shading)
                # The ray sent on by the backdrop rule counts only if it hit the vase;
                # from there the path is traced in full.
                keep = ~(far & (depth == 1)) | (si.shape == vase)
                ds = mi.DirectionSample3f(scene, si=si, ref=prev_si)
                # The camera hit sampled every light: there, a light's own pdf is the
                # one to weigh against; later, the pdf of choosing it too.
                em_pdf = dr.select(depth == 1, ds.emitter.pdf_direction(prev_si, ds, ~prev_delta),
                                   scene.pdf_emitter_direction(prev_si, ds, ~prev_delta))
                emitted = throughput * mis_weight(prev_pdf, em_pdf) * ds.emitter.eval(si, prev_pdf > 0.0)
                result += dr.select(~far, emitted, 0.0)
                bounce += dr.select(far & (depth > 1), emitted, 0.0)

                active_next = (depth + 1 < self.max_depth) & si.is_valid() & keep
                bsdf = si.bsdf(ray)
                active_em = active_next & mi.has_flag(bsdf.flags(), mi.BSDFFlags.Smooth)
                ds, em_weight = scene.sample_emitter_direction(si, sampler.next_2d(), True, active_em)
                active_em &= ds.pdf != 0.0
                wo = si.to_local(ds.d)
                sample_1, sample_2 = sampler.next_1d(), sampler.next_2d()
                value, pdf, bs, weight = bsdf.eval_pdf_sample(ctx, si, wo, sample_1, sample_2, active_next)
                mis_em = dr.select(ds.delta, 1.0, mis_weight(ds.pdf, pdf))
                lit_here = throughput * value * em_weight * mis_em
                result += dr.select(active_em & ~far, lit_here, 0.0)
                bounce += dr.select(active_em & far, lit_here, 0.0)

                ray = si.spawn_ray(si.to_world(bs.wo))
                throughput *= weight
                eta *= bs.eta
                prev_si = mi.Interaction3f(si)
                prev_pdf = bs.pdf
                prev_delta = mi.has_flag(bs.sampled_type, mi.BSDFFlags.Delta)
                depth[si.is_valid()] += 1

                peak = dr.max(throughput)
                rr_prob = dr.minimum(peak * dr.square(eta), 0.95)
                rr_active = depth >= self.rr_depth
                throughput[rr_active] *= dr.rcp(rr_prob)
                rr_continue = sampler.next_1d() < rr_prob
                active = active_next & (~rr_active | rr_continue) & (peak != 0.0)
                pi = scene.ray_intersect_preliminary(ray, coherent=False, active=active)

            return (dr.select(valid, result, 0.0), valid,
                    [dr.select(far, 1.0, 0.0), bounce.x, bounce.y, bounce.z, albedo.x, albedo.y, albedo.z,
                     normal.x, normal.y, normal.z])

    mi.register_integrator(PLUGIN, lambda props: PlatePath(props))
    _registered[PLUGIN] = PlatePath
