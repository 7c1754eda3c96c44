"""Studios and quality presets: plain data loaded from TOML files in ``scenes/``.

A studio (``scenes/<name>.toml``) fixes everything about an image except the vase:
camera, lights, backdrop, material, exposure. Every image of a studio is therefore
lit, framed and exposed identically, and vases share one scale (the camera frames a
fixed number of model units, whatever the vase). A user adds a studio by dropping a
file in ``scenes/`` or by passing the file's path.

Quality presets (``scenes/quality.toml``) are chosen by a measured error: the PSNR of
the tone-mapped image against a 4096-spp reference of the same scene. Each preset
records the PSNR it was measured at.

Nothing here imports the renderer; :mod:`vaserender.render.mitsuba` turns these dataclasses
into a Mitsuba scene.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tomllib
from dataclasses import asdict, dataclass
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any, Mapping

from vaserender.errors import StudioError
from vaserender.resources import scenes

#: The catalogue shipped with vaserender, searched for studios by name last (after
#: ``VASERENDER_SCENES`` and ``./scenes``).
SCENES_DIR = scenes()
QUALITY_FILE = "quality.toml"

PROJECTIONS = ("perspective", "orthographic")
MATERIALS = ("roughplastic", "diffuse", "flat")
BACKDROPS = ("cyclorama", "plain")
ALPHAS = ("opaque", "object")
SAMPLERS = ("independent", "stratified", "multijitter", "orthogonal", "ldsampler")
DENOISE = ("none", "fast", "balanced", "high")
#: How camera samples that land on a cyclorama get their light (see vaserender.render.plate_path).
BACKDROP_LIGHTS = ("traced", "plate")


@dataclass(frozen=True, kw_only=True)
class Camera:
    """Where the camera stands. ``frame`` is the height in model units covered by the
    image at the vase axis, so every vase of a studio has the same scale."""

    projection: str = "perspective"
    fov: float = 24.0
    elevation: float = 10.0
    azimuth: float = 0.0
    frame: float = 7.4
    target_height: float = 2.5

    @property
    def distance(self) -> float:
        """Distance from the camera to the target on the vase axis."""
        if self.projection == "orthographic":
            return 60.0
        return self.frame / 2.0 / math.tan(math.radians(self.fov) / 2.0)


@dataclass(frozen=True, kw_only=True)
class Light:
    """A rectangular area light facing ``target``; ``intensity`` scales its radiance."""

    name: str
    position: tuple[float, float, float]
    target: tuple[float, float, float]
    size: tuple[float, float]
    intensity: float
    colour: tuple[float, float, float] = (1.0, 1.0, 1.0)


@dataclass(frozen=True, kw_only=True)
class Material:
    """The vase surface. ``flat`` is unshaded (the vase's coverage, in ``colour``)."""

    type: str = "diffuse"
    colour: tuple[float, float, float] = (0.8, 0.8, 0.8)
    roughness: float = 0.1
    ior: float = 1.5


@dataclass(frozen=True, kw_only=True)
class Backdrop:
    """``cyclorama`` is geometry (floor curving up into a wall behind the vase);
    ``plain`` is a colour composited behind the vase.

    A cyclorama with a ``floor_colour`` is graded: the floor has that albedo, the
    curve blends it into ``colour``, the albedo of the wall (None: one colour).
    """

    type: str = "plain"
    colour: tuple[float, float, float] = (1.0, 1.0, 1.0)
    floor_colour: tuple[float, float, float] | None = None
    distance: float = 6.0
    radius: float = 6.0
    extent: float = 60.0


@dataclass(frozen=True, kw_only=True)
class Studio:
    """Everything about an image except the vase. Colours are linear RGB in [0, 1]."""

    name: str
    camera: Camera
    material: Material
    backdrop: Backdrop
    lights: tuple[Light, ...] = ()
    ambient: float = 0.0
    exposure: float = 0.0
    alpha: str = "opaque"
    description: str = ""
    source: str = ""

    @property
    def shaded(self) -> bool:
        """False for a ``flat`` material: the image is the coverage mask, no light transport."""
        return self.material.type != "flat"

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out.pop("source")
        if out["backdrop"]["floor_colour"] is None:  # an ungraded backdrop keeps its digest
            out["backdrop"].pop("floor_colour")
        return out

    def digest(self) -> str:
        """A short hash of the studio's content (not of its file name or location)."""
        text = json.dumps(self.to_dict(), sort_keys=True)
        return hashlib.blake2b(text.encode(), digest_size=6).hexdigest()


@dataclass(frozen=True, kw_only=True)
class Quality:
    """A quality preset: how an image is sampled, and the PSNR it was measured at.

    Attributes:
        sampler: Mitsuba sampler plugin (``orthogonal``, ``multijitter``, ...).
        spp: samples per pixel of the beauty pass.
        max_depth: path depth (4 is indistinguishable from 6 for these studios).
        rr_depth: the path depth from which Russian roulette may end a path (Mitsuba's
            default 5); on a dark backdrop an early start ends most backdrop paths
            after their first bounce, where they carry little light.
        denoise: Intel Open Image Denoise quality, or ``none``.
        guide_spp: samples per pixel (independent sampler) of the denoiser's albedo and
            normal guide pass; 0 denoises the colour alone.
        aov_spp: samples per pixel of the separate pass for the mask and the AOVs.
        segments, subdivisions: mesh resolution (around the axis; per profile interval).
        psnr_target: the PSNR (dB) against a 4096-spp reference the preset must reach.
        psnr_measured: the noise-free PSNR the preset reached at 512 px when it was
            chosen (0 if never measured).
        flip_measured: its mean ꟻLIP against the reference at 512 px (0 if never measured).
        min_size: the smallest image side (px) at which the preset stays clean; below
            it the denoiser has too few pixels and the picture dissolves into blotches.
        backdrop_light: ``traced``, a full path for every camera sample (references), or
            ``plate``: on a cyclorama, a camera sample on the backdrop takes its light
            from a plate of the empty studio, less the vase's shadow and plus the light
            the vase throws back (:mod:`vaserender.render.plate_path`).
        outline_spp: with the plate, samples per pixel added along the vase's outline
            (0: none).
    """

    name: str
    sampler: str = "orthogonal"
    spp: int = 16
    max_depth: int = 4
    rr_depth: int = 5
    denoise: str = "none"
    guide_spp: int = 4
    aov_spp: int = 16
    segments: int = 192
    subdivisions: int = 8
    psnr_target: float = 0.0
    psnr_measured: float = 0.0
    flip_measured: float = 0.0
    min_size: int = 8
    backdrop_light: str = "traced"
    outline_spp: int = 0

    def settings(self) -> dict[str, Any]:
        return asdict(self)

    def render_settings(self) -> dict[str, Any]:
        """The settings that decide the pixels: :meth:`settings` without the name and the
        figures measured for the preset (re-measuring them changes no image)."""
        s = self.settings()
        for key in ("name", *MEASURED_FIELDS):
            s.pop(key)
        return s


#: Quality fields that describe a preset's measured result rather than how it renders.
MEASURED_FIELDS = ("psnr_target", "psnr_measured", "flip_measured", "min_size")

#: Survey grade: the noise-free PSNR (dB) and the mean ꟻLIP a preset must reach at 512 px.
SURVEY_PSNR_DB = 47.0
SURVEY_FLIP = 0.03


def survey_grade(quality: str | Quality | Mapping[str, Any], size: int) -> tuple[bool, str]:
    """Whether images of ``quality`` at ``size`` px are fit for a survey, and why (not).

    ``quality``: a preset name, a :class:`Quality`, or its settings as recorded in an
    image's or a dataset's metadata (:meth:`Quality.settings`). Survey grade is the
    preset's measured noise-free PSNR of at least :data:`SURVEY_PSNR_DB` and mean ꟻLIP
    of at most :data:`SURVEY_FLIP`, at a size no smaller than its ``min_size``.
    Settings recorded before ꟻLIP was measured are not survey grade.
    """
    if isinstance(quality, str):
        quality = load_quality(quality)
    s = quality.settings() if isinstance(quality, Quality) else dict(quality)
    name = s.get("name", "the preset")
    psnr, flip = float(s.get("psnr_measured", 0.0)), float(s.get("flip_measured", 0.0))
    if psnr < SURVEY_PSNR_DB:
        return False, f"quality {name} was measured at {psnr:g} dB, below the survey grade of {SURVEY_PSNR_DB:g} dB"
    if not 0.0 < flip <= SURVEY_FLIP:
        what = "no ꟻLIP measured" if flip <= 0.0 else f"a mean ꟻLIP of {flip:g}"
        return False, f"quality {name} has {what}; survey grade needs at most {SURVEY_FLIP:g}"
    warning = size_warning(s, size)
    if warning:
        return False, warning
    return True, f"quality {name} at {size} px is survey grade ({psnr:g} dB, ꟻLIP {flip:g})"


def size_warning(quality: Quality | Mapping[str, Any], size: int, studio: Studio | None = None) -> str | None:
    """A warning when ``size`` px is too small for ``quality`` to stay clean, else None.

    ``quality``: a :class:`Quality` or its recorded settings. A ``studio`` without light
    transport (``flat``) is never denoised, so it has no such size.
    """
    if studio is not None and not studio.shaded:
        return None
    s = quality.settings() if isinstance(quality, Quality) else dict(quality)
    low = int(s.get("min_size", 8))
    if size < low:
        return (f"quality {s.get('name', '')} at {size} px dissolves into blotches (the denoiser has too "
                f"few pixels); it stays clean from {low} px: use a larger size or a finer preset")
    return None


# --------------------------------------------------------------------------- loading


def scenes_dirs() -> list[Traversable]:
    """Where studios are looked up by name: ``$VASERENDER_SCENES`` (``os.pathsep``-separated),
    then ``./scenes``, then the catalogue shipped with vaserender (:data:`SCENES_DIR`)."""
    dirs: list[Traversable] = [Path(p) for p in os.environ.get("VASERENDER_SCENES", "").split(os.pathsep) if p]
    dirs += [Path.cwd() / "scenes", SCENES_DIR]
    seen: list[Traversable] = []
    for d in dirs:
        if _folder_key(d) not in [_folder_key(s) for s in seen]:
            seen.append(d)
    return seen


def _folder_key(folder: Traversable) -> Traversable:
    return folder.resolve() if isinstance(folder, Path) else folder


def available_studios() -> list[str]:
    names: set[str] = set()
    for d in scenes_dirs():
        if d.is_dir():
            names.update(p.name.removesuffix(".toml") for p in d.iterdir()
                         if p.name.endswith(".toml") and p.name != QUALITY_FILE)
    return sorted(names)


def find_studio(name_or_path: str | os.PathLike | Traversable) -> Traversable:
    """Resolve a studio name (``catalogue``) or a path to a ``.toml`` file; a file found in
    :func:`scenes_dirs` (a Traversable) is returned as it is."""
    if not isinstance(name_or_path, (str, os.PathLike)):
        return name_or_path
    text = str(name_or_path)
    path = Path(text)
    if text.endswith(".toml") or os.sep in text or path.is_file():
        if not path.is_file():
            raise StudioError(f"{path}: no such studio file")
        return path
    for d in scenes_dirs():
        candidate = d / f"{text}.toml"
        if candidate.is_file() and candidate.name != QUALITY_FILE:
            return candidate
    known = ", ".join(available_studios()) or "none"
    raise StudioError(f"unknown studio {text!r}; available: {known} (or pass a .toml path)")


def load_studio(name_or_path: str | os.PathLike | Traversable) -> Studio:
    """Load and validate a studio by name or path; errors name the file and key."""
    path = find_studio(name_or_path)
    data = _read_toml(path)
    return parse_studio(data, name=Path(path.name).stem, source=str(path))


def _read_toml(path: Traversable) -> dict[str, Any]:
    try:
        return tomllib.loads(path.read_bytes().decode("utf-8-sig"))  # a byte-order mark is ignored, as everywhere
    except UnicodeDecodeError:
        raise StudioError(f"{path}: not a UTF-8 text file") from None
    except tomllib.TOMLDecodeError as err:
        raise StudioError(f"{path}: not valid TOML ({err})") from None
    except OSError as err:
        raise StudioError(f"{path}: cannot read ({err.strerror})") from None


class _Reader:
    """Typed access to a TOML table with errors naming the file and the key."""

    def __init__(self, data: Mapping[str, Any], where: str, prefix: str = ""):
        if not isinstance(data, Mapping):
            raise StudioError(f"{where}: key '{prefix.rstrip('.')}' must be a table")
        self.data, self.where, self.prefix = data, where, prefix
        self.used: set[str] = set()

    def _fail(self, key: str, msg: str) -> StudioError:
        return StudioError(f"{self.where}: key '{self.prefix}{key}' {msg}")

    def get(self, key: str, default: Any = ...) -> Any:
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                raise self._fail(key, "is missing")
            return default
        return self.data[key]

    def number(self, key: str, default: Any = ..., *, low: float | None = None,
               high: float | None = None, positive: bool = False) -> float:
        v = self.get(key, default)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise self._fail(key, f"must be a finite number, got {v!r}")
        if positive and not v > 0:
            raise self._fail(key, f"must be positive, got {v!r}")
        if (low is not None and v < low) or (high is not None and v > high):
            raise self._fail(key, f"must be between {low} and {high}, got {v!r}")
        return float(v)

    def integer(self, key: str, default: Any = ..., *, low: int = 1, high: int = 1 << 20) -> int:
        v = self.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int) or not low <= v <= high:
            raise self._fail(key, f"must be an integer from {low} to {high}, got {v!r}")
        return int(v)

    def choice(self, key: str, options: tuple[str, ...], default: Any = ...) -> str:
        v = self.get(key, default)
        if v not in options:
            raise self._fail(key, f"must be one of {', '.join(options)}, got {v!r}")
        return str(v)

    def string(self, key: str, default: Any = ...) -> str:
        v = self.get(key, default)
        if not isinstance(v, str):
            raise self._fail(key, f"must be a string, got {v!r}")
        return v

    def vector(self, key: str, n: int, default: Any = ..., *, colour: bool = False) -> tuple[float, ...]:
        v = self.get(key, default)
        if (
            not isinstance(v, (list, tuple))
            or len(v) != n
            or any(isinstance(c, bool) or not isinstance(c, (int, float)) or not math.isfinite(c) for c in v)
        ):
            raise self._fail(key, f"must be a list of {n} numbers, got {v!r}")
        if colour and any(not 0.0 <= c <= 1.0 for c in v):
            raise self._fail(key, f"must hold linear RGB values in [0, 1], got {v!r}")
        return tuple(float(c) for c in v)

    def table(self, key: str, required: bool = True) -> "_Reader":
        v = self.get(key, ... if required else {})
        return _Reader(v, self.where, f"{self.prefix}{key}.")

    def finish(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            raise self._fail(unknown[0], "is not a known setting")


def parse_studio(data: Mapping[str, Any], *, name: str, source: str = "<studio>") -> Studio:
    """Validate a studio table (the parsed TOML) into a :class:`Studio`."""
    top = _Reader(data, source)
    cam = top.table("camera")
    projection = cam.choice("projection", PROJECTIONS, "perspective")
    camera = Camera(
        projection=projection,
        fov=cam.number("fov", 24.0, low=0.5, high=120.0),
        elevation=cam.number("elevation", 10.0, low=-89.0, high=89.0),
        azimuth=cam.number("azimuth", 0.0, low=-360.0, high=360.0),
        frame=cam.number("frame", 7.4, positive=True),
        target_height=cam.number("target_height", 2.5),
    )
    cam.finish()

    mat = top.table("material")
    material = Material(
        type=mat.choice("type", MATERIALS),
        colour=mat.vector("colour", 3, (0.8, 0.8, 0.8), colour=True),
        roughness=mat.number("roughness", 0.1, low=0.001, high=1.0),
        ior=mat.number("ior", 1.5, low=1.0, high=3.0),
    )
    mat.finish()

    bd = top.table("backdrop")
    backdrop = Backdrop(
        type=bd.choice("type", BACKDROPS),
        colour=bd.vector("colour", 3, (1.0, 1.0, 1.0), colour=True),
        floor_colour=bd.vector("floor_colour", 3, None, colour=True) if "floor_colour" in bd.data else None,
        distance=bd.number("distance", 6.0, positive=True),
        radius=bd.number("radius", 6.0, positive=True),
        extent=bd.number("extent", 60.0, positive=True),
    )
    bd.finish()

    raw_lights = top.get("lights", [])
    if not isinstance(raw_lights, list):
        raise StudioError(f"{source}: key 'lights' must be an array of tables ([[lights]])")
    lights = []
    for i, raw in enumerate(raw_lights):
        lr = _Reader(raw, source, f"lights[{i}].")
        lights.append(
            Light(
                name=lr.string("name", f"light{i}"),
                position=lr.vector("position", 3),
                target=lr.vector("target", 3, (0.0, 0.0, 2.5)),
                size=lr.vector("size", 2),
                intensity=lr.number("intensity", low=0.0, high=1e6),
                colour=lr.vector("colour", 3, (1.0, 1.0, 1.0), colour=True),
            )
        )
        if min(lights[-1].size) <= 0:
            raise StudioError(f"{source}: key 'lights[{i}].size' must be positive")
        lr.finish()
    amb = top.table("ambient", required=False)
    ambient = amb.number("intensity", 0.0, low=0.0, high=1e6)
    amb.finish()

    studio = Studio(
        name=name,
        camera=camera,
        material=material,
        backdrop=backdrop,
        lights=tuple(lights),
        ambient=ambient,
        exposure=top.number("exposure", 0.0, low=-20.0, high=20.0),
        alpha=top.choice("alpha", ALPHAS, "opaque"),
        description=top.string("description", ""),
        source=source,
    )
    top.finish()
    if studio.shaded and not lights and ambient == 0.0:
        raise StudioError(f"{source}: key 'lights' is empty and there is no ambient light")
    if studio.backdrop.floor_colour is not None and studio.backdrop.type != "cyclorama":
        raise StudioError(f"{source}: key 'backdrop.floor_colour' needs a cyclorama backdrop")
    if studio.backdrop.type == "cyclorama" and studio.alpha == "object":
        raise StudioError(f"{source}: key 'alpha' = 'object' needs a plain backdrop, not a cyclorama")
    return studio


def load_qualities(path: str | os.PathLike | None = None) -> dict[str, Quality]:
    """The quality presets, by name, from ``quality.toml`` in the first of :func:`scenes_dirs`
    that has one (or from ``path``)."""
    if path is None:
        for d in scenes_dirs():
            if (d / QUALITY_FILE).is_file():
                path = d / QUALITY_FILE
                break
        else:
            raise StudioError(f"no {QUALITY_FILE} in {', '.join(map(str, scenes_dirs()))}")
    else:
        path = Path(path)
    data = _read_toml(path)
    out = {}
    for name, table in data.items():
        r = _Reader(table, str(path), f"{name}.")
        out[name] = Quality(
            name=name,
            sampler=r.choice("sampler", SAMPLERS, "orthogonal"),
            spp=r.integer("spp", 16, high=1 << 16),
            max_depth=r.integer("max_depth", 4, low=1, high=64),
            rr_depth=r.integer("rr_depth", 5, low=1, high=64),
            denoise=r.choice("denoise", DENOISE, "none"),
            guide_spp=r.integer("guide_spp", 4, low=0, high=1 << 12),
            aov_spp=r.integer("aov_spp", 16, high=1 << 12),
            segments=r.integer("segments", 192, low=8, high=4096),
            subdivisions=r.integer("subdivisions", 8, low=1, high=64),
            psnr_target=r.number("psnr_target", 0.0, low=0.0, high=200.0),
            psnr_measured=r.number("psnr_measured", 0.0, low=0.0, high=200.0),
            flip_measured=r.number("flip_measured", 0.0, low=0.0, high=1.0),
            min_size=r.integer("min_size", 8, low=1, high=1 << 16),
            backdrop_light=r.choice("backdrop_light", BACKDROP_LIGHTS, "traced"),
            outline_spp=r.integer("outline_spp", 0, low=0, high=1 << 12),
        )
        r.finish()
        if out[name].sampler == "orthogonal":
            for key in ("spp", "aov_spp"):
                if not _is_prime_square(getattr(out[name], key)):
                    raise StudioError(
                        f"{path}: key '{name}.{key}' must be the square of a prime (4, 9, 25, 49, ...) "
                        f"for the orthogonal sampler, got {getattr(out[name], key)}"
                    )
    if not out:
        raise StudioError(f"{path}: defines no quality preset")
    return out


def _is_prime_square(n: int) -> bool:
    root = math.isqrt(n)
    return root * root == n and root >= 2 and all(root % d for d in range(2, math.isqrt(root) + 1))


def load_quality(name: str, path: str | os.PathLike | None = None) -> Quality:
    """One quality preset by name (see :func:`load_qualities`)."""
    presets = load_qualities(path)
    if name not in presets:
        raise StudioError(f"unknown quality {name!r}; available: {', '.join(presets)}")
    return presets[name]


__all__ = [
    "BACKDROP_LIGHTS",
    "Backdrop",
    "Camera",
    "Light",
    "MEASURED_FIELDS",
    "Material",
    "Quality",
    "Studio",
    "StudioError",
    "available_studios",
    "find_studio",
    "load_qualities",
    "load_quality",
    "load_studio",
    "parse_studio",
    "scenes_dirs",
    "size_warning",
    "survey_grade",
    "SURVEY_FLIP",
    "SURVEY_PSNR_DB",
]
