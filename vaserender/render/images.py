"""Image writers: 8-bit sRGB PNG with metadata text chunks, linear EXR with AOVs, and AOV PNGs.

The AOV PNGs carry the object mask (8-bit, coverage times 255) and the depth (16-bit,
model units times :data:`DEPTH_PNG_LEVELS_PER_UNIT`, 0 off the vase) for tools that read
only ordinary images; the EXR keeps them at full precision.

Both write atomically through :func:`vaserender.io.atomic_path`: a failure never
leaves a partial image behind. They take a :class:`vaserender.render.mitsuba.RenderedImage`
(or anything with ``rgba``, ``aovs`` and ``metadata``) and never import the renderer.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from vaserender.io import atomic_path, to_jsonable

#: PNG zlib level: 4 is within 3 % of 9 in size for these images and several times faster.
PNG_COMPRESS_LEVEL = 4
#: Depth PNG levels per model unit: a 16-bit PNG holds distances up to 256 units, in 1/256 steps.
DEPTH_PNG_LEVELS_PER_UNIT = 256
#: Subfolder of an image's folder that holds its mask and depth PNGs.
AOV_PNG_FOLDER = "aov"


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """The sRGB transfer function of linear values, clipped to [0, 1]."""
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def to_srgb8(rgba: np.ndarray) -> np.ndarray:
    """``(h, w, 4)`` uint8: sRGB-encoded colour, alpha kept linear."""
    out = np.empty(rgba.shape, dtype=np.uint8)
    out[..., :3] = np.round(srgb_encode(rgba[..., :3]) * 255.0)
    out[..., 3:] = np.round(np.clip(rgba[..., 3:], 0.0, 1.0) * 255.0)
    return out


def png_text(metadata: Mapping[str, Any]) -> dict[str, str]:
    """The PNG text chunks of an image: one per top-level key, plus the whole as JSON."""
    meta = to_jsonable(dict(metadata))
    chunks = {"vaserender": json.dumps(meta, sort_keys=True)}
    for key in ("vase_id", "studio", "quality", "seed", "orientation", "genotype_id"):
        if key in meta:
            chunks[key] = str(meta[key])
    if "settings" in meta:
        chunks["settings"] = json.dumps(meta["settings"], sort_keys=True)
    if "software" in meta:
        chunks["software"] = " ".join(f"{k}/{v}" for k, v in sorted(meta["software"].items()))
    return chunks


def write_png(path: str | os.PathLike, image: Any, *, alpha: bool | None = None) -> Path:
    """Write ``image`` as an 8-bit sRGB PNG with its metadata in text chunks.

    ``alpha``: write RGBA (default: when any pixel is not opaque), else RGB.
    """
    from PIL import Image
    from PIL.PngImagePlugin import PngInfo

    rgba8 = to_srgb8(np.asarray(image.rgba, dtype=np.float32))
    if alpha is None:
        alpha = bool((rgba8[..., 3] < 255).any())
    pixels = rgba8 if alpha else np.ascontiguousarray(rgba8[..., :3])
    info = PngInfo()
    for key, value in png_text(image.metadata).items():
        info.add_text(key, value)
    path = Path(path)
    with atomic_path(path) as tmp:
        Image.fromarray(pixels, mode="RGBA" if alpha else "RGB").save(
            tmp, format="PNG", pnginfo=info, compress_level=PNG_COMPRESS_LEVEL
        )
    return path


def read_png_metadata(path: str | os.PathLike) -> dict[str, Any]:
    """The ``vaserender`` metadata of a PNG written by :func:`write_png`."""
    from PIL import Image

    with Image.open(path) as im:
        text = im.text.get("vaserender")  # type: ignore[attr-defined]
    return json.loads(text) if text else {}


def write_exr(path: str | os.PathLike, image: Any, *, half: bool = True) -> Path:
    """Write a linear EXR: R, G, B, A plus the AOVs present in ``image.aovs``.

    Channels: ``mask``, ``depth`` (float32 always), ``normal.X/Y/Z``,
    ``albedo.R/G/B``. ``half`` stores colour, mask, normals and albedo as float16.
    The metadata goes in a ``vaserender`` string attribute.
    """
    import OpenEXR

    ftype = np.float16 if half else np.float32
    rgba = np.asarray(image.rgba, dtype=np.float32)
    channels: dict[str, np.ndarray] = {}
    for i, c in enumerate("RGBA"):
        channels[c] = np.ascontiguousarray(rgba[..., i].astype(ftype))
    aovs = getattr(image, "aovs", {}) or {}
    if "mask" in aovs:
        channels["mask"] = np.ascontiguousarray(aovs["mask"].astype(ftype))
    if "depth" in aovs:
        channels["depth"] = np.ascontiguousarray(aovs["depth"].astype(np.float32))
    for name, comps in (("normal", "XYZ"), ("albedo", "RGB")):
        if name in aovs:
            for i, c in enumerate(comps):
                channels[f"{name}.{c}"] = np.ascontiguousarray(aovs[name][..., i].astype(ftype))
    header = {
        "compression": OpenEXR.ZIP_COMPRESSION,
        "type": OpenEXR.scanlineimage,
        "vaserender": json.dumps(to_jsonable(dict(image.metadata)), sort_keys=True),
    }
    path = Path(path)
    with atomic_path(path) as tmp:
        with OpenEXR.File(header, channels) as f:
            f.write(str(tmp))
    return path


def read_exr(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Channels (name -> array) and the ``vaserender`` metadata of an EXR."""
    import OpenEXR

    with OpenEXR.File(str(path), separate_channels=True) as f:
        meta = f.header().get("vaserender")
        channels = {name: np.array(ch.pixels) for name, ch in f.channels().items()}
    return channels, (json.loads(meta) if isinstance(meta, str) else {})


def aov_png_names(stem: str) -> tuple[str, str]:
    """File names of an image's mask and depth PNGs."""
    return f"{stem}_mask.png", f"{stem}_depth.png"


def write_aov_pngs(mask_path: str | os.PathLike, depth_path: str | os.PathLike, image: Any) -> None:
    """Write ``image.aovs``' mask as an 8-bit PNG and its depth as a 16-bit PNG.

    Mask: ``round(255 * coverage)``. Depth: ``round(depth * DEPTH_PNG_LEVELS_PER_UNIT)``
    where the vase covers the pixel, else 0; a distance beyond the 16-bit range is an
    error. Both carry the image's metadata and the depth its scale (``depth_scale``,
    model units per level) in text chunks.
    """
    from PIL import Image
    from PIL.PngImagePlugin import PngInfo

    aovs = getattr(image, "aovs", {}) or {}
    if "mask" not in aovs or "depth" not in aovs:
        raise ValueError("the image has no mask and depth AOVs; render it with aovs=True")
    mask = np.asarray(aovs["mask"], dtype=np.float64)
    levels = np.where(mask > 0, np.round(np.asarray(aovs["depth"], dtype=np.float64) * DEPTH_PNG_LEVELS_PER_UNIT), 0)
    if levels.max() > np.iinfo(np.uint16).max:
        raise ValueError(f"depth {levels.max() / DEPTH_PNG_LEVELS_PER_UNIT:.1f} exceeds the depth PNG's range "
                         f"({np.iinfo(np.uint16).max / DEPTH_PNG_LEVELS_PER_UNIT:.1f} model units)")
    for path, pixels, extra in (
        (mask_path, np.round(np.clip(mask, 0.0, 1.0) * 255.0).astype(np.uint8), {}),
        (depth_path, levels.astype(np.uint16), {"depth_scale": repr(1.0 / DEPTH_PNG_LEVELS_PER_UNIT)}),
    ):
        info = PngInfo()
        for key, value in {**png_text(image.metadata), **extra}.items():
            info.add_text(key, value)
        with atomic_path(Path(path)) as tmp:
            Image.fromarray(pixels).save(tmp, format="PNG", pnginfo=info, compress_level=PNG_COMPRESS_LEVEL)


def read_depth_png(path: str | os.PathLike) -> np.ndarray:
    """``(h, w)`` depth in model units from a depth PNG (0 off the vase)."""
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im, dtype=np.float64) / DEPTH_PNG_LEVELS_PER_UNIT


__all__ = ["AOV_PNG_FOLDER", "DEPTH_PNG_LEVELS_PER_UNIT", "PNG_COMPRESS_LEVEL", "aov_png_names", "png_text", "read_depth_png", "read_exr",
           "read_png_metadata", "write_aov_pngs", "write_exr", "write_png"]
