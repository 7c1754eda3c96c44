"""Studio rendering with Mitsuba 3 on the CPU (``llvm_ad_rgb``).

This is the only module of vaserender that imports Mitsuba and Dr.Jit (it hands them
to :mod:`vaserender.render.plate_path`, which defines an integrator).

A :class:`Renderer` is long-lived: it builds the scenes of one studio and quality
preset once, then renders vase after vase by replacing the mesh's vertices, normals
and faces through ``mi.traverse`` / ``params.update()``. Nothing is reloaded and no
kernel is recompiled between images (the kernels only see the mesh through buffers).

Each image takes up to three passes:

* the **beauty pass**: a path tracer (depth from the quality preset) through the
  studio's lights, backdrop and material. In a cyclorama studio with
  ``backdrop_light = "plate"`` it is the plate path tracer
  (:mod:`~vaserender.render.plate_path`): camera samples on the backdrop take a
  plate of the empty studio (rendered once per renderer), less the vase's shadow
  and plus the light it throws back; it gives the denoiser's guides itself, and an
  **outline pass** adds ``outline_spp`` samples to the pixels along the vase's outline;
* with denoising and Mitsuba's path tracer, the **guide pass**: the same scene seen
  by a bare ``aov`` integrator (its own sensor, ``guide_spp`` multijitter samples) for
  the albedo and normal guides of Intel Open Image Denoise, noise-free and anti-aliased. It costs
  a fraction of a path-traced sample;
  wrapping the path tracer in an ``aov`` integrator instead made Mitsuba 3.9 launch
  two path-tracing kernels per image, which doubled the beauty pass;

and, when AOVs are asked for, the **AOV pass**: a cheap pass over the vase alone
that gives its coverage (the object mask and the alpha of ``object`` studios),
depth, normals and albedo. A ``flat`` (silhouette) studio needs only the AOV pass.

Determinism: box reconstruction filter, a fixed thread count and an explicit seed
give the same pixels for the same vase, studio, quality and seed.
"""

from __future__ import annotations

import contextlib
import math
import os
import threading
from dataclasses import dataclass, field, replace
from typing import Any, Iterator

import numpy as np

from vaserender import __version__
from vaserender.core.genotype import Genotypes
from vaserender.errors import RendererUnavailable
from vaserender.render.images import srgb_encode, to_srgb8
from vaserender.render.output import ORIENTATIONS, check_orientation
from vaserender.render.studio import Quality, Studio

VARIANT = "llvm_ad_rgb"
#: Largest image side accepted (memory of the film and the denoiser grows with its square).
MAX_SIZE = 4096
MIN_SIZE = 8
LLVM_MIN_MAJOR = 16
AOV_NAMES = ("mask", "depth", "normal", "albedo")

_LLVM_FIX = (
    "install a newer LLVM (Debian 12: `apt-get install libllvm19`) and, if several are "
    "installed, select it with DRJIT_LIBLLVM_PATH=/usr/lib/x86_64-linux-gnu/libLLVM-19.so"
)


_backend_lock = threading.Lock()
_backend_checked: dict[str, Any] = {}


def check_backend(threads: int | None = None) -> dict[str, str]:
    """Select ``llvm_ad_rgb``, fix the thread count and run a tiny kernel.

    Returns the software versions. Raises :class:`RendererUnavailable` with the fix
    when Mitsuba, the variant or LLVM is unusable.
    """
    with _backend_lock:
        try:
            import drjit as dr
            import mitsuba as mi
        except ImportError as err:
            raise RendererUnavailable(
                f"cannot import Mitsuba 3 ({err}); install it with `pip install mitsuba==3.9.1 drjit==1.5.0`"
            ) from None
        if threads is not None:
            dr.set_thread_count(int(threads))
        if _backend_checked:
            return dict(_backend_checked["versions"])
        if VARIANT not in mi.variants():
            raise RendererUnavailable(
                f"this Mitsuba build has no {VARIANT} variant (it has {', '.join(mi.variants())})"
            )
        if not dr.has_backend(dr.JitBackend.LLVM):
            raise RendererUnavailable(f"Dr.Jit could not load an LLVM library; {_LLVM_FIX}")
        version = tuple(dr.detail.llvm_version())
        if version[0] < LLVM_MIN_MAJOR:
            # LLVM 15 aborts the process at the first render ("Cannot select ... fminimum").
            raise RendererUnavailable(
                f"Dr.Jit loaded LLVM {'.'.join(map(str, version))}, too old for Mitsuba 3.9 "
                f"(needs {LLVM_MIN_MAJOR} or newer); {_LLVM_FIX}"
            )
        try:
            mi.set_variant(VARIANT)
            mi.set_log_level(mi.LogLevel.Error)
            x = dr.arange(mi.Float, 16)
            y = dr.sum(dr.minimum(x * 0.5, 3.0) + dr.sqrt(x))
            dr.eval(y)
            value = float(y[0] if dr.width(y) else y)
        except Exception as err:  # noqa: BLE001 - any failure here means the backend is unusable
            raise RendererUnavailable(f"a test kernel failed on {VARIANT} ({err}); {_LLVM_FIX}") from None
        if not math.isfinite(value):
            raise RendererUnavailable(f"a test kernel on {VARIANT} returned {value}; {_LLVM_FIX}")
        import importlib.metadata as md

        versions = {
            "vaserender": __version__,
            "mitsuba": mi.__version__,
            "drjit": dr.__version__,
            "llvm": ".".join(map(str, version)),
        }
        try:
            versions["pyoidn"] = md.version("pyoidn")
        except md.PackageNotFoundError:
            pass
        _backend_checked["versions"] = versions
        return dict(versions)


@contextlib.contextmanager
def kernel_log() -> Iterator[list[dict[str, Any]]]:
    """Record the Dr.Jit kernels launched inside the block (Dr.Jit's kernel history).

    Yields a list filled on exit with one ``{"type", "cache_hit", "compiled"}`` dict
    per launch; ``compiled`` is True for a JIT kernel that was not in the in-memory
    cache, i.e. a recompilation.
    """
    check_backend()
    import drjit as dr

    log: list[dict[str, Any]] = []
    dr.kernel_history_clear()
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        yield log
    finally:
        history = dr.kernel_history()
        dr.set_flag(dr.JitFlag.KernelHistory, False)
        for entry in history:
            jit = entry.get("type") == dr.KernelType.JIT
            hit = bool(entry.get("cache_hit", True))
            log.append({"type": str(entry.get("type")), "cache_hit": hit, "compiled": jit and not hit})


# --------------------------------------------------------------------------- data


@dataclass(frozen=True, kw_only=True)
class RenderedImage:
    """One rendered image.

    Attributes:
        rgba: ``(h, w, 4)`` float32, linear RGB after exposure, composited as the
            studio asks, and straight (not premultiplied) alpha (1 for ``opaque`` studios).
        alpha: True when the alpha channel is the vase's coverage and belongs in the
            picture file (``object`` studios); False for an opaque picture.
        aovs: when asked: ``mask`` (h, w) coverage of the vase in [0, 1], ``depth``
            (h, w) distance along the ray (0 off the vase), ``normal`` (h, w, 3) world
            shading normals, ``albedo`` (h, w, 3).
        metadata: what is needed to reproduce the image (studio, quality, seed, versions).
    """

    rgba: np.ndarray
    alpha: bool = False
    aovs: dict[str, np.ndarray] = field(default_factory=dict)
    metadata: dict[str, Any] = field(default_factory=dict)

    def srgb8(self) -> np.ndarray:
        """``(h, w, 4)`` uint8: the sRGB transfer of ``rgba`` (alpha kept linear)."""
        return to_srgb8(self.rgba)


def psnr(image: np.ndarray, reference: np.ndarray) -> float:
    """PSNR (dB) of two tone-mapped images in [0, 1] (or of two linear ones, tone-mapped here)."""
    a = np.asarray(image, dtype=np.float64)
    b = np.asarray(reference, dtype=np.float64)
    mse = float(np.mean((a - b) ** 2))
    return float("inf") if mse == 0 else 10.0 * math.log10(1.0 / mse)


def tone_mapped(rgba: np.ndarray) -> np.ndarray:
    """RGB in [0, 1] as written to the PNG (before 8-bit quantisation), as seen on white.

    An image with alpha (straight colour) is first laid over white, so that its
    edges count: the colour of a transparent pixel says nothing on its own.
    """
    rgba = np.asarray(rgba)
    a = rgba[..., 3:4]
    if np.all(a == 1.0):
        return srgb_encode(rgba[..., :3])
    return srgb_encode(rgba[..., :3] * a + (1.0 - a))


# --------------------------------------------------------------------------- geometry


@dataclass(frozen=True, kw_only=True)
class MeshArrays:
    """Triangle mesh arrays in model units: vertices (V, 3), normals (V, 3), faces (F, 3)."""

    vertices: np.ndarray
    normals: np.ndarray
    faces: np.ndarray

    @staticmethod
    def from_trimesh(mesh: Any) -> "MeshArrays":
        return MeshArrays(
            vertices=np.ascontiguousarray(mesh.vertices, dtype=np.float32),
            normals=np.ascontiguousarray(mesh.vertex_normals, dtype=np.float32),
            faces=np.ascontiguousarray(mesh.faces, dtype=np.uint32),
        )


def vase_mesh(
    genotypes: Genotypes, index: int, *, orientation: str = "upright", kind: str = "solid",
    segments: int = 192, subdivisions: int = 8,
) -> MeshArrays:
    """The render mesh of one vase; ``inverted`` is the flipped genotype (same camera)."""
    from vaserender.geometry.mesh import render_mesh

    check_orientation(orientation)
    g = genotypes[index] if orientation == "upright" else genotypes[index].flip()
    return MeshArrays.from_trimesh(render_mesh(g, 0, kind=kind, segments=segments, subdivisions=subdivisions))


def cyclorama(distance: float, radius: float, extent: float, azimuth_deg: float, steps: int = 48) -> MeshArrays:
    """A floor (z = 0) curving up into a wall behind the vase, seen from the camera side.

    In the camera's frame the camera looks along +y; the floor runs from ``-extent``
    to ``distance``, a quarter circle of ``radius`` turns it up into a wall at
    ``distance + radius`` that rises to ``extent``. See :func:`cyclorama_grade` for the
    blend from floor to wall at each vertex.
    """
    a = np.linspace(-math.pi / 2, 0.0, steps)
    arc_y = distance + radius * np.cos(a)
    arc_z = radius + radius * np.sin(a)
    ys = np.concatenate([[-extent], arc_y, [distance + radius]])
    zs = np.concatenate([[0.0], arc_z, [extent]])
    ny = np.concatenate([[0.0], -np.cos(a), [-1.0]])
    nz = np.concatenate([[1.0], -np.sin(a), [0.0]])
    m = len(ys)
    xs = np.array([-extent, extent])
    v = np.zeros((m, 2, 3))
    v[:, :, 0] = xs[None, :]
    v[:, :, 1] = ys[:, None]
    v[:, :, 2] = zs[:, None]
    nrm = np.zeros((m, 2, 3))
    nrm[:, :, 1] = ny[:, None]
    nrm[:, :, 2] = nz[:, None]
    idx = np.arange(m * 2).reshape(m, 2)
    a0, a1, b0, b1 = idx[:-1, 0], idx[:-1, 1], idx[1:, 0], idx[1:, 1]
    # Wound so the geometric normal faces the camera side (up on the floor, -y on the wall).
    faces = np.concatenate([np.stack([a0, a1, b1], 1), np.stack([a0, b1, b0], 1)])
    # Camera azimuth phi sits at direction (sin phi, -cos phi): rotate the camera frame by phi.
    phi = math.radians(azimuth_deg)
    rot = np.array([[math.cos(phi), -math.sin(phi), 0], [math.sin(phi), math.cos(phi), 0], [0, 0, 1]])
    v = v.reshape(-1, 3) @ rot.T
    nrm = nrm.reshape(-1, 3) @ rot.T
    return MeshArrays(vertices=v.astype(np.float32), normals=nrm.astype(np.float32), faces=faces.astype(np.uint32))


def cyclorama_grade(steps: int = 48) -> np.ndarray:
    """``(V,)`` per vertex of :func:`cyclorama`: 0 on the floor, rising smoothly along the
    curve to 1 where the wall starts (a graded sweep from floor to wall albedo)."""
    a = np.linspace(0.0, 1.0, steps)
    t = np.concatenate([[0.0], a * a * (3.0 - 2.0 * a), [1.0]])
    return np.repeat(t, 2).astype(np.float32)


def emitter_weight(light: Any, target: np.ndarray) -> float:
    """How much light a rectangle sends to ``target``: its luminance times the solid angle
    it covers from there (its cosine included), the sampling weight of its emitter.

    Mitsuba otherwise picks among emitters uniformly, so a weak rim light would get as
    many shadow rays as the key.
    """
    pos, aim = np.asarray(light.position, float), np.asarray(light.target, float)
    to_light = pos - target
    d2 = float(to_light @ to_light)
    facing = abs(float((aim - pos) @ -to_light)) / (np.linalg.norm(aim - pos) * math.sqrt(d2) + 1e-12)
    lum = float(np.asarray(light.colour) @ np.array([0.2126, 0.7152, 0.0722]))
    return lum * light.intensity * light.size[0] * light.size[1] * facing / max(d2, 1e-6)


def vase_bounds(vertices: np.ndarray) -> tuple[float, float, float]:
    """The upright cylinder about the z axis that holds a mesh: ``(radius, z0, z1)``,
    padded a little (``vertices``: ``(V, 3)`` model units). The triangles lie within
    their vertices' radius, so nothing of the vase is outside."""
    v = np.asarray(vertices, np.float64)
    radius = float(np.sqrt(np.max(v[:, 0] ** 2 + v[:, 1] ** 2)))
    pad = 1e-3 * max(radius, float(np.ptp(v[:, 2])), 1.0)
    return radius + pad, float(v[:, 2].min()) - pad, float(v[:, 2].max()) + pad


def resize_linear(image: np.ndarray, size: int | tuple[int, int]) -> np.ndarray:
    """``(h, w, c)`` float resampled to ``size`` (a side, or ``(height, width)``) by linear
    interpolation between pixel centres, edges held (Pillow's bilinear filter, plane by
    plane); the image itself when it already has that size."""
    from PIL import Image

    out_h, out_w = (size, size) if isinstance(size, int) else size
    if image.shape[:2] == (out_h, out_w):
        return np.ascontiguousarray(image, np.float32)
    return np.stack([np.asarray(Image.fromarray(np.ascontiguousarray(image[..., i], np.float32)).resize(
        (out_w, out_h), Image.Resampling.BILINEAR)) for i in range(image.shape[-1])], -1)


#: Pixels whose samples' mean normal is shorter than this take the outline pass.
OUTLINE_NORMAL = 0.95
#: Width of the blur of the vase's bounce light on the backdrop, as a share of the image side.
BOUNCE_SIGMA = 1.0 / 64.0


def smooth_over(values: np.ndarray, share: np.ndarray, *, sigma: float) -> np.ndarray:
    """``values`` ``(h, w, c)``, each pixel's sum over its samples of a quantity that only
    a ``share`` ``(h, w)`` of them carry, blurred over those samples alone (a Gaussian
    of ``sigma`` px normalised by the blurred share) and given back in the same units.

    The blur runs on blocks of about ``sigma / 2`` px and is interpolated back (the result
    is smooth at that scale anyway): a full-size blur cost 0.09 s at 512 px.
    """
    from PIL import Image
    from scipy.ndimage import gaussian_filter

    h, w = share.shape
    if sigma <= 0.0:
        return values
    k = max(1, int(sigma // 2))
    planes = [np.ascontiguousarray(values[..., i], np.float32) for i in range(values.shape[-1])]
    planes.append(np.ascontiguousarray(share, np.float32))
    pooled = np.stack([np.asarray(Image.fromarray(p).reduce(k)) for p in planes], -1)
    pooled = gaussian_filter(pooled, (sigma / k, sigma / k, 0.0), mode="nearest", truncate=3.0)
    den = pooled[..., -1:]
    mean = np.where(den > 1e-6, pooled[..., :-1] / np.maximum(den, 1e-6), 0.0)
    return resize_linear(mean, (h, w)) * share[..., None]


def camera_origin(studio: Studio) -> tuple[np.ndarray, np.ndarray]:
    """Camera position and target on the vase axis."""
    cam = studio.camera
    el, az = math.radians(cam.elevation), math.radians(cam.azimuth)
    target = np.array([0.0, 0.0, cam.target_height])
    direction = np.array([math.sin(az) * math.cos(el), -math.cos(az) * math.cos(el), math.sin(el)])
    return target + cam.distance * direction, target


# --------------------------------------------------------------------------- scene dicts


def _rgb(c: tuple[float, float, float], scale: float = 1.0) -> dict[str, Any]:
    return {"type": "rgb", "value": [float(v) * scale for v in c]}


def _sensor_dict(mi: Any, studio: Studio, size: int, sampler: str, spp: int) -> dict[str, Any]:
    origin, target = camera_origin(studio)
    look = mi.ScalarTransform4f().look_at(origin=origin.tolist(), target=target.tolist(), up=[0, 0, 1])
    film = {
        "type": "hdrfilm",
        "width": size,
        "height": size,
        "rfilter": {"type": "box"},
        "pixel_format": "rgba",
        "component_format": "float32",
    }
    sampler_dict: dict[str, Any] = {"type": sampler, "sample_count": spp}
    cam = studio.camera
    far = max(4.0 * cam.distance, 500.0)
    if cam.projection == "orthographic":
        half = cam.frame / 2.0
        return {
            "type": "orthographic",
            "to_world": look @ mi.ScalarTransform4f().scale([half, half, 1.0]),
            "near_clip": 0.01,
            "far_clip": far,
            "film": film,
            "sampler": sampler_dict,
        }
    return {
        "type": "perspective",
        "fov": cam.fov,
        "fov_axis": "y",
        "to_world": look,
        "near_clip": 0.05,
        "far_clip": far,
        "film": film,
        "sampler": sampler_dict,
    }


def _vase_bsdf(studio: Studio) -> dict[str, Any]:
    mat = studio.material
    if mat.type == "roughplastic":
        inner = {
            "type": "roughplastic",
            "distribution": "ggx",
            "alpha": mat.roughness,
            "int_ior": mat.ior,
            "diffuse_reflectance": _rgb(mat.colour),
        }
    else:
        inner = {"type": "diffuse", "reflectance": _rgb(mat.colour)}
    return {"type": "twosided", "bsdf": inner}


def _placeholder_mesh(mi: Any, name: str, bsdf: dict[str, Any]) -> Any:
    props = mi.Properties()
    props["bsdf"] = mi.load_dict(bsdf)
    mesh = mi.Mesh(name, 3, 1, props=props, has_vertex_normals=True)
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float([0, 0, 0, 1e-4, 0, 0, 0, 1e-4, 0])
    params["vertex_normals"] = mi.Float([0, 0, 1] * 3)
    params["faces"] = mi.UInt([0, 1, 2])
    params.update()
    return mesh


def _mesh_object(mi: Any, name: str, arrays: MeshArrays, bsdf: dict[str, Any],
                 colours: np.ndarray | None = None) -> Any:
    """A mesh with ``bsdf``; ``colours`` ``(V, 3)`` become its ``vertex_color`` attribute."""
    props = mi.Properties()
    props["bsdf"] = mi.load_dict(bsdf)
    mesh = mi.Mesh(name, len(arrays.vertices), len(arrays.faces), props=props, has_vertex_normals=True)
    if colours is not None:
        mesh.add_attribute("vertex_color", 3, np.ascontiguousarray(colours, np.float32).ravel().tolist())
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(arrays.vertices.ravel())
    params["vertex_normals"] = mi.Float(arrays.normals.ravel())
    params["faces"] = mi.UInt(arrays.faces.ravel())
    params.update()
    return mesh


def _backdrop_mesh(mi: Any, studio: Studio) -> Any:
    """The cyclorama, one albedo or graded from ``floor_colour`` to ``colour``."""
    bd = studio.backdrop
    arrays = cyclorama(bd.distance, bd.radius, bd.extent, studio.camera.azimuth)
    if bd.floor_colour is None:
        return _mesh_object(mi, "backdrop", arrays,
                            {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": _rgb(bd.colour)}})
    t = cyclorama_grade()[:, None]
    colours = (1.0 - t) * np.asarray(bd.floor_colour) + t * np.asarray(bd.colour)
    bsdf = {"type": "twosided", "bsdf": {"type": "diffuse",
                                         "reflectance": {"type": "mesh_attribute", "name": "vertex_color"}}}
    return _mesh_object(mi, "backdrop", arrays, bsdf, colours)


def beauty_scene_dict(
    mi: Any, studio: Studio, *, size: int, sampler: str, spp: int, max_depth: int, vase: Any, rr_depth: int = 5,
    integrator: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The studio's beauty-pass scene as a Mitsuba dict (``vase`` is a mesh object).

    ``integrator``: another integrator than Mitsuba's path tracer (the plate path tracer).
    """
    scene: dict[str, Any] = {
        "type": "scene",
        "integrator": integrator or {"type": "path", "max_depth": max_depth, "rr_depth": rr_depth,
                                     "hide_emitters": True},
        "sensor": _sensor_dict(mi, studio, size, sampler, spp),
        "vase": vase,
    }
    if studio.backdrop.type == "cyclorama":
        scene["backdrop"] = _backdrop_mesh(mi, studio)
    _, aim = camera_origin(studio)
    for i, light in enumerate(studio.lights):
        w, h = light.size
        to_world = mi.ScalarTransform4f().look_at(
            origin=list(light.position), target=list(light.target), up=[0, 0, 1]
        ) @ mi.ScalarTransform4f().scale([w / 2.0, h / 2.0, 1.0])
        # Built here, one by one, so the scene lists the lights in a fixed order: the
        # emitter order decides which light a random number picks, hence the pixels.
        scene[f"light_{i}"] = mi.load_dict({
            "type": "rectangle",
            "to_world": to_world,
            "emitter": {"type": "area", "radiance": _rgb(light.colour, light.intensity),
                        "sampling_weight": emitter_weight(light, aim)},
        })
    if studio.ambient > 0:
        # Its irradiance on an upward-facing surface, in the units of emitter_weight.
        scene["ambient"] = {"type": "constant", "radiance": _rgb((1.0, 1.0, 1.0), studio.ambient),
                            "sampling_weight": math.pi * studio.ambient}
    return scene


def aov_scene_dict(mi: Any, studio: Studio, *, size: int, sampler: str, spp: int, vase: Any) -> dict[str, Any]:
    """The vase alone, for its coverage, depth, normals and albedo (no light transport)."""
    return {
        "type": "scene",
        "integrator": {
            "type": "aov",
            "aovs": "depth:depth,normal:sh_normal,albedo:albedo",
            # Depth 1 traces only the camera ray: its alpha is the vase's coverage.
            "integrator": {"type": "path", "max_depth": 1, "hide_emitters": True},
        },
        "sensor": _sensor_dict(mi, studio, size, sampler, spp),
        "vase": vase,
    }


# --------------------------------------------------------------------------- renderer


class _Denoiser:
    """Intel Open Image Denoise on the CPU, with albedo and normal guides; one filter reused."""

    def __init__(self, quality: str, threads: int, guides: bool = True):
        """``guides``: albedo and normal guides. They come from a primary-ray pass and
        are noise-free, yet telling OIDN so (``cleanAux``) cost 0.7-0.9 dB at 512 px
        (it then trusts their anti-aliasing over the colour's): it is left off."""
        import pyoidn

        self.guides = guides
        self._oidn = pyoidn
        self.device = pyoidn.Device()
        self.device.set_int("numThreads", int(threads))
        self.device.commit()
        self.filter = pyoidn.Filter(self.device, pyoidn.OIDN_FILTER_TYPE_RT)
        self.filter.set_bool("hdr", True)
        self.filter.set_bool("cleanAux", False)
        # A fixed input scale: OIDN's automatic exposure is a parallel reduction whose
        # result changes with thread timing, which made pixels differ between runs.
        self.filter.set_float("inputScale", 1.0)
        self.filter.set_quality(
            {"fast": pyoidn.OIDN_QUALITY_FAST, "balanced": pyoidn.OIDN_QUALITY_BALANCED,
             "high": pyoidn.OIDN_QUALITY_HIGH}[quality]
        )
        self._shape: tuple[int, ...] | None = None

    def __call__(self, color: np.ndarray, albedo: np.ndarray | None = None,
                 normal: np.ndarray | None = None) -> np.ndarray:
        """Denoised ``(h, w, 3)`` linear RGB; ``albedo`` and ``normal`` when built with guides."""
        p = self._oidn
        if self._shape != color.shape:
            self.color = np.zeros(color.shape, np.float32)
            self.output = np.zeros(color.shape, np.float32)
            f = self.filter
            f.set_image(p.OIDN_IMAGE_COLOR, self.color, p.OIDN_FORMAT_FLOAT3)
            if self.guides:
                self.albedo = np.zeros(color.shape, np.float32)
                self.normal = np.zeros(color.shape, np.float32)
                f.set_image(p.OIDN_IMAGE_ALBEDO, self.albedo, p.OIDN_FORMAT_FLOAT3)
                f.set_image(p.OIDN_IMAGE_NORMAL, self.normal, p.OIDN_FORMAT_FLOAT3)
            f.set_image(p.OIDN_IMAGE_OUTPUT, self.output, p.OIDN_FORMAT_FLOAT3)
            f.commit()
            self._shape = color.shape
        np.maximum(color, 0.0, out=self.color)
        if self.guides:
            np.clip(albedo, 0.0, 1.0, out=self.albedo)
            np.clip(normal, -1.0, 1.0, out=self.normal)
        self.filter.execute()
        err = self.device.get_error()
        if err:
            raise RuntimeError(f"Open Image Denoise failed: {err}")
        return self.output.copy()

    def close(self) -> None:
        self.filter.release()
        self.device.release()


class Renderer:
    """A long-lived renderer: one studio, one quality, one size, built once per process.

    Args:
        studio: the studio (:func:`vaserender.render.studio.load_studio`).
        quality: the preset (:func:`vaserender.render.studio.load_quality`).
        size: image side in pixels (square images).
        threads: Dr.Jit and denoiser threads (fixed for determinism); default all cores.
        mesh_kind: ``solid`` (thin-walled closed vase) or ``skin`` (open outer surface).
        spp: override the preset's samples per pixel (references, benchmarks).

    Example:
        >>> r = Renderer(load_studio("catalogue"), load_quality("draft"), size=64)
        >>> img = r.render(genotypes, 0, orientation="upright", seed=1)
        >>> img.rgba.shape
        (64, 64, 4)
    """

    def __init__(
        self, studio: Studio, quality: Quality, *, size: int = 512, threads: int | None = None,
        mesh_kind: str = "solid", spp: int | None = None, denoise: str | None = None,
    ):
        if isinstance(size, bool) or not isinstance(size, int) or not MIN_SIZE <= size <= MAX_SIZE:
            raise ValueError(f"size must be an integer from {MIN_SIZE} to {MAX_SIZE}, got {size!r}")
        if mesh_kind not in ("solid", "skin"):
            raise ValueError(f"mesh_kind must be 'solid' or 'skin', got {mesh_kind!r}")
        self.threads = int(threads or os.cpu_count() or 1)
        self.versions = check_backend(self.threads)
        import drjit as dr
        import mitsuba as mi

        self._mi, self._dr = mi, dr
        self.studio, self.quality, self.size, self.mesh_kind = studio, quality, size, mesh_kind
        self.spp = int(spp or quality.spp)
        self.denoise = quality.denoise if denoise is None else denoise
        if not studio.shaded:
            self.denoise = "none"
        self._denoiser = (
            _Denoiser(self.denoise, self.threads, guides=quality.guide_spp > 0) if self.denoise != "none" else None
        )

        vase_bsdf = _vase_bsdf(studio)
        self._aov_mesh = _placeholder_mesh(mi, "vase", {"type": "diffuse", "reflectance": _rgb(studio.material.colour)})
        self._aov_scene = mi.load_dict(
            aov_scene_dict(mi, studio, size=size, sampler=quality.sampler, spp=quality.aov_spp, vase=self._aov_mesh)
        )
        self._aov_params = mi.traverse(self._aov_scene)
        self._scene = None
        # The plate path tracer (its own guides, the outline pass) and, for a backdrop
        # that is geometry, its plate (the empty studio, rendered at the first image).
        self.plate_path = studio.shaded and quality.backdrop_light == "plate"
        self.plate = self.plate_path and studio.backdrop.type == "cyclorama"
        self._plate: np.ndarray | None = None
        if studio.shaded:
            self._mesh = _placeholder_mesh(mi, "vase", vase_bsdf)
            self._scene = mi.load_dict(
                beauty_scene_dict(
                    mi, studio, size=size, sampler=quality.sampler, spp=self.spp,
                    max_depth=quality.max_depth, rr_depth=quality.rr_depth, vase=self._mesh,
                    integrator=self._plate_integrator_dict() if self.plate_path else None,
                )
            )
            self._params = mi.traverse(self._scene)
            if self.plate_path:
                self._scene.integrator().vase = mi.ShapePtr(self._mesh)
                self._outline_sampler = mi.load_dict({"type": "independent", "sample_count": max(quality.outline_spp, 1)})
            if self._denoiser is not None and quality.guide_spp > 0 and not self.plate_path:
                # Stratified (multijitter) samples anti-alias the guides' edges at a few spp.
                self._guide_sensor = mi.load_dict(_sensor_dict(mi, studio, size, "multijitter", quality.guide_spp))
                # AOVs alone, without a nested integrator: a third of the cost of one
                # that also traces a depth-1 path for colour and alpha.
                self._guide_integrator = mi.load_dict({"type": "aov", "aovs": "albedo:albedo,normal:sh_normal"})

    # ---------------------------------------------------------------- public

    def settings(self) -> dict[str, Any]:
        """The preset's settings as used (after overrides), for the image metadata.

        The thread count is left out: with the box filter it does not change a pixel,
        and images must not differ by which machine or worker made them.
        """
        s = self.quality.settings()
        s.update(spp=self.spp, denoise=self.denoise, size=self.size, mesh_kind=self.mesh_kind, filter="box")
        if not self.plate_path:
            s.update(backdrop_light="traced", outline_spp=0)
        return s

    def render(
        self, genotypes: Genotypes, index: int, *, orientation: str = "upright", seed: int = 0,
        aovs: bool = False,
    ) -> RenderedImage:
        """Render vase ``index`` of ``genotypes`` (upright or inverted) with ``seed``."""
        check_orientation(orientation)
        arrays = vase_mesh(
            genotypes, index, orientation=orientation, kind=self.mesh_kind,
            segments=self.quality.segments, subdivisions=self.quality.subdivisions,
        )
        image = self.render_arrays(arrays, seed=seed, aovs=aovs)
        vase = {"orientation": orientation, "genotype_id": genotypes[index].ids()[0],
                "genotype": {"x": genotypes.x[index].tolist(), "breaks": genotypes.breaks[index].tolist()}}
        return replace(image, metadata={**image.metadata, **vase})

    def render_arrays(self, arrays: MeshArrays, *, seed: int = 0, aovs: bool = False) -> RenderedImage:
        """Render any mesh (model units, base on z = 0) in this studio."""
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2**32:
            raise ValueError(f"seed must be an integer in [0, 2**32), got {seed!r}")
        mi = self._mi
        seed = int(seed)
        st = self.studio
        aux = None
        if aovs or self._scene is None:
            self._set_mesh(self._aov_params, arrays)
            # Channels: R G B A depth normal(3) albedo(3); alpha is the vase's coverage.
            aux = np.array(mi.render(self._aov_scene, seed=seed), dtype=np.float32)
        backdrop = np.asarray(st.backdrop.colour, np.float32)
        # An opaque picture on a plain backdrop is denoised whole, backdrop included:
        # composited afterwards, the 1-spp beauty alpha left its edges aliased.
        opaque_plain = st.backdrop.type == "plain" and st.alpha != "object"
        composited = False
        if self._scene is None:
            mask = aux[..., 3]
            rgb = np.asarray(st.material.colour, np.float32) * mask[..., None]
        else:
            self._set_mesh(self._params, arrays)
            if self.plate_path:
                self._scene.integrator().set_bounds(*vase_bounds(arrays.vertices))
            out = np.array(mi.render(self._scene, seed=seed), dtype=np.float32)
            if self.plate_path and self.quality.outline_spp:
                self._refine_outline(out, seed)
            rgb = out[..., :3]
            if self.plate:
                # Channel 4: the share of each pixel's samples that took the backdrop rule.
                rgb = rgb + out[..., 4:5] * self.plate_image()
            # Without backdrop geometry (and with emitters hidden) alpha is the vase's coverage.
            mask = out[..., 3]
            gain = np.float32(2.0 ** st.exposure)
            if self._denoiser is not None:
                if opaque_plain:
                    rgb = rgb + (1.0 - mask[..., None]) * (backdrop / gain)
                    composited = True
                if self._denoiser.guides:
                    if self.plate_path:
                        # The plate path tracer's own camera hits (channels 8-13).
                        albedo, normal = out[..., 8:11], out[..., 11:14]
                    else:
                        # A guide pass; channels: albedo(3) normal(3).
                        g = np.array(
                            mi.render(self._scene, sensor=self._guide_sensor, integrator=self._guide_integrator,
                                      seed=seed),
                            dtype=np.float32,
                        )
                        albedo, normal = g[..., 0:3], g[..., 3:6]
                    if opaque_plain:
                        albedo = albedo + (1.0 - mask[..., None]) * backdrop
                    rgb = self._denoiser(rgb, albedo, normal)
                else:
                    rgb = self._denoiser(rgb)
            if self.plate:
                # The light the vase throws on the backdrop comes from few rays: it is
                # smooth but spiky, and the denoiser would take it for fireflies.
                rgb = rgb + smooth_over(out[..., 5:8], out[..., 4], sigma=BOUNCE_SIGMA * self.size)
            rgb = rgb * gain
        rgba = np.empty(mask.shape + (4,), np.float32)
        if st.backdrop.type == "plain" and not opaque_plain:
            # Straight alpha: the vase's own colour where it covers, backdrop elsewhere.
            a = mask[..., None]
            rgba[..., :3] = np.where(a > 1e-3, rgb / np.maximum(a, 1e-3), backdrop)
            rgba[..., 3] = mask
        elif opaque_plain and not composited:
            rgba[..., :3] = rgb + (1.0 - mask[..., None]) * backdrop
            rgba[..., 3] = 1.0
        else:
            rgba[..., :3] = rgb
            rgba[..., 3] = 1.0
        channels: dict[str, np.ndarray] = {}
        if aovs:
            mask = aux[..., 3]
            a = np.maximum(mask, 1e-6)[..., None]
            covered = (mask > 0)[..., None]
            channels = {
                "mask": mask.copy(),
                "depth": np.where(mask > 0, aux[..., 4] / a[..., 0], 0.0).astype(np.float32),
                "normal": np.where(covered, aux[..., 5:8] / a, 0.0).astype(np.float32),
                "albedo": np.where(covered, aux[..., 8:11] / a, 0.0).astype(np.float32),
            }
        return RenderedImage(rgba=rgba, alpha=st.alpha == "object", aovs=channels, metadata=self._metadata(seed))

    def close(self) -> None:
        """Release the denoiser; the scenes go with the object."""
        if self._denoiser is not None:
            self._denoiser.close()
            self._denoiser = None

    def __enter__(self) -> "Renderer":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def plate_image(self) -> np.ndarray:
        """``(size, size, 3)`` linear RGB (before exposure): the empty studio, rendered once
        (``PLATE_SPP`` samples, fixed seed) at up to ``PLATE_SIZE`` px and interpolated
        to the image (it is smooth)."""
        if self._plate is None:
            from vaserender.render import plate_path

            mi = self._mi
            side = min(self.size, plate_path.PLATE_SIZE)
            empty = _placeholder_mesh(mi, "vase", _vase_bsdf(self.studio))
            scene = mi.load_dict(beauty_scene_dict(
                mi, self.studio, size=side, sampler="independent", spp=plate_path.PLATE_SPP,
                max_depth=self.quality.max_depth, vase=empty,
                integrator=self._plate_integrator_dict(rr_depth=5, backdrop_rule=False),
            ))
            scene.integrator().vase = mi.ShapePtr(empty)
            plate = np.array(mi.render(scene, seed=plate_path.PLATE_SEED), dtype=np.float32)[..., :3]
            self._plate = resize_linear(plate, self.size)
        return self._plate

    # ---------------------------------------------------------------- internals

    def _refine_outline(self, out: np.ndarray, seed: int) -> np.ndarray:
        """Average ``outline_spp`` more samples into the pixels of ``out`` (``(h, w, C)``, the
        plate path tracer's film) along the vase's outline: those whose samples hit both
        the vase and the backdrop, and their four neighbours. The outline held 40 % of
        the error in 1 % of the pixels; a fixed thread count and a sum in NumPy keep
        the result the same from run to run. Returns the ``(h, w)`` mask of the pixels refined."""
        from scipy.ndimage import binary_dilation

        mi, dr = self._mi, self._dr
        far, hit = out[..., 4], out[..., 3]
        # Samples that disagree: on the vase and the backdrop (or nothing, on a plain
        # backdrop), or on faces turned apart (the lip of the mouth, a ray through a
        # crack between triangles); and, at one sample per pixel, neighbours that do.
        turned = (hit == 1.0) & (np.linalg.norm(out[..., 11:14], axis=-1) < OUTLINE_NORMAL)
        mixed = ((far > 0.0) & (far < 1.0)) | ((hit > 0.0) & (hit < 1.0)) | turned
        for side in (far, hit):
            across, down = np.abs(np.diff(side, axis=1)) > 0.5, np.abs(np.diff(side, axis=0)) > 0.5
            mixed[:, 1:] |= across
            mixed[:, :-1] |= across
            mixed[1:] |= down
            mixed[:-1] |= down
        edge = binary_dilation(mixed)  # and their four neighbours
        ys, xs = np.nonzero(edge)
        n, k = len(ys), self.quality.outline_spp
        if n == 0:
            return edge
        sampler = self._outline_sampler
        sampler.seed((seed ^ 0x6A09E667) & 0xFFFFFFFF, n * k)
        pixel = dr.arange(mi.UInt32, n * k) // dr.opaque(mi.UInt32, k)
        x = dr.gather(mi.UInt32, mi.UInt32(xs.astype(np.uint32)), pixel)
        y = dr.gather(mi.UInt32, mi.UInt32(ys.astype(np.uint32)), pixel)
        pos = (mi.Vector2f(mi.Float(x), mi.Float(y)) + sampler.next_2d()) * dr.opaque(mi.Float, 1.0 / self.size)
        sensor = self._scene.sensors()[0]
        ray, _ = sensor.sample_ray_differential(0.0, 0.0, pos, mi.Point2f(0.5))
        L, valid, aovs = self._scene.integrator().sample(self._scene, sampler, ray, None, mi.Bool(True))
        channels = [L.x, L.y, L.z, dr.select(valid, 1.0, 0.0), *aovs]
        for c in channels:
            dr.schedule(c)
        dr.eval()
        samples = np.stack([np.asarray(c, np.float32) for c in channels], -1).reshape(n, k, -1)
        spp = self.spp
        out[ys, xs] = (out[ys, xs] * spp + samples.sum(1)) / (spp + k)
        return edge

    def _plate_integrator_dict(self, *, rr_depth: int | None = None, backdrop_rule: bool = True) -> dict[str, Any]:
        from vaserender.render import plate_path

        plate_path.register(self._mi, self._dr)
        return {"type": plate_path.PLUGIN, "max_depth": self.quality.max_depth,
                "rr_depth": self.quality.rr_depth if rr_depth is None else rr_depth, "backdrop_rule": backdrop_rule}

    def _set_mesh(self, params: Any, arrays: MeshArrays) -> None:
        mi = self._mi
        params["vase.vertex_positions"] = mi.Float(arrays.vertices.ravel())
        params["vase.vertex_normals"] = mi.Float(arrays.normals.ravel())
        params["vase.faces"] = mi.UInt(arrays.faces.ravel())
        params.update()

    def _metadata(self, seed: int) -> dict[str, Any]:
        return {
            "studio": self.studio.name,
            "studio_digest": self.studio.digest(),
            "quality": self.quality.name,
            "settings": self.settings(),
            "seed": seed,
            "software": dict(self.versions),
        }


# --------------------------------------------------------------------------- naive recipe


def render_naive(
    studio: Studio, arrays: MeshArrays, *, size: int, spp: int = 64, max_depth: int = 6,
    seed: int = 0, sampler: str = "independent",
) -> np.ndarray:
    """What a newcomer writes: a fresh ``mi.load_dict`` scene per image (benchmark baseline).

    Returns the same ``(h, w, 4)`` linear RGBA as :attr:`RenderedImage.rgba` for an
    ``opaque`` studio (exposure applied, alpha 1).
    """
    check_backend()
    import mitsuba as mi

    vase = _mesh_object(mi, "vase", arrays, _vase_bsdf(studio))
    scene = mi.load_dict(
        beauty_scene_dict(mi, studio, size=size, sampler=sampler, spp=spp, max_depth=max_depth, vase=vase)
    )
    out = np.array(mi.render(scene, seed=seed), dtype=np.float32)
    rgba = np.empty(out.shape[:2] + (4,), np.float32)
    rgba[..., :3] = out[..., :3] * np.float32(2.0 ** studio.exposure)
    if studio.backdrop.type == "plain":
        rgba[..., :3] += (1.0 - out[..., 3:4]) * np.asarray(studio.backdrop.colour, np.float32)
    rgba[..., 3] = 1.0
    return rgba


__all__ = [
    "AOV_NAMES",
    "MAX_SIZE",
    "MIN_SIZE",
    "MeshArrays",
    "ORIENTATIONS",
    "RenderedImage",
    "Renderer",
    "RendererUnavailable",
    "check_backend",
    "kernel_log",
    "psnr",
    "render_naive",
    "srgb_encode",
    "to_srgb8",
    "tone_mapped",
    "vase_mesh",
]
