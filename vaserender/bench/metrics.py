"""Image metrics shared by the render benchmarks: references, their noise, PSNR, ꟻLIP
and the figure-ground contrast across a vase's outline.

Images are ``(h, w, 4)`` linear RGBA (as :attr:`vaserender.render.mitsuba.RenderedImage.rgba`),
compared once tone-mapped as they are written to the PNG
(:func:`vaserender.render.mitsuba.tone_mapped`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy import ndimage

from vaserender.render.mitsuba import tone_mapped


def tone_mapped_mse(a: np.ndarray, b: np.ndarray) -> float:
    """Mean squared difference of two ``(h, w, 4)`` linear images once tone-mapped."""
    return float(np.mean((tone_mapped(a).astype(np.float64) - tone_mapped(b)) ** 2))


@dataclasses.dataclass(frozen=True, kw_only=True)
class Reference:
    """A converged image and how noisy it still is.

    ``halves``: ``(2, h, w, 4)`` linear means of the even and of the odd passes.
    ``mask``: ``(h, w)`` the vase's coverage (None if not kept). ``image`` is their mean; ``noise_mse`` estimates the tone-mapped mean squared
    error of ``image`` against the noise-free image: the two halves are independent,
    each twice as noisy as the whole, so ``MSE(half0, half1) = 4 * noise_mse``.
    """

    halves: np.ndarray
    mask: np.ndarray | None = None

    @property
    def image(self) -> np.ndarray:
        return self.halves.mean(axis=0, dtype=np.float64).astype(np.float32)

    @property
    def noise_mse(self) -> float:
        return tone_mapped_mse(self.halves[0], self.halves[1]) / 4.0


def reference_mse(rgba: np.ndarray, ref: Reference) -> float:
    """Tone-mapped mean squared error of a ``(h, w, 4)`` linear image against a reference."""
    return tone_mapped_mse(rgba, ref.image)


def psnr_db(mse: float) -> float:
    """PSNR in dB (2 decimals) of a mean squared error of values in [0, 1]; inf for 0 or less."""
    return round(10.0 * math.log10(1.0 / mse), 2) if mse > 0 else float("inf")


def flip_map(rgba: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """``(h, w)`` ꟻLIP error in [0, 1] of a linear image against a linear reference.

    Both are tone-mapped as written to the PNG and compared as LDR sRGB images at
    ꟻLIP's default viewing condition (67 pixels per degree).
    """
    import flip_evaluator

    ref = np.ascontiguousarray(tone_mapped(reference), dtype=np.float32)
    test = np.ascontiguousarray(tone_mapped(rgba), dtype=np.float32)
    error, _, _ = flip_evaluator.evaluate(ref, test, "LDR", inputsRGB=True, applyMagma=False,
                                          computeMeanError=False)
    return np.asarray(error, dtype=np.float32).reshape(ref.shape[:2])


def flip_summary(error: np.ndarray) -> dict[str, float]:
    """Mean and 99th percentile of a ꟻLIP map (4 decimals)."""
    return {"flip_mean": round(float(np.mean(error)), 4), "flip_p99": round(float(np.percentile(error, 99)), 4)}


def srgb_luminance(srgb: np.ndarray) -> np.ndarray:
    """``(h, w)`` luminance of ``(h, w, 3)`` sRGB-encoded values in [0, 1] (Rec. 709 weights)."""
    return np.asarray(srgb[..., :3], np.float64) @ np.array([0.2126, 0.7152, 0.0722])


def outline_steps(srgb: np.ndarray, mask: np.ndarray, *, band: int = 2) -> np.ndarray:
    """The luminance step across the silhouette, at every outline pixel.

    ``srgb``: ``(h, w, 3)`` the picture as written (sRGB in [0, 1]); ``mask``: ``(h, w)``
    the vase's coverage. Inside is coverage above 0.5. The inner band is the inside
    pixels within ``band`` pixels of the outside, the outer band the outside pixels
    within ``band`` pixels of the inside. At each outline pixel (an inside pixel next
    to the outside) the step is ``|mean luminance of the inner band - mean of the
    outer band|`` over the ``(2 band + 3)``-pixel square around it: local, so a foot
    that fades into the floor counts even where the shoulders stand out. Returns the
    steps ``(n,)`` in [0, 1], one per outline pixel (empty without an outline).
    """
    inside = np.asarray(mask) > 0.5
    if inside.all() or not inside.any():
        return np.zeros(0)
    lum = srgb_luminance(srgb)
    depth_in = ndimage.distance_transform_edt(inside)
    depth_out = ndimage.distance_transform_edt(~inside)
    inner = inside & (depth_in <= band)
    outer = ~inside & (depth_out <= band)
    outline = inside & (depth_in <= 1.0)
    win = 2 * band + 3

    def local_mean(band_mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        count = ndimage.uniform_filter(band_mask.astype(np.float64), win, mode="constant")
        total = ndimage.uniform_filter(np.where(band_mask, lum, 0.0), win, mode="constant")
        return total / np.maximum(count, 1e-12), count

    mean_in, n_in = local_mean(inner)
    mean_out, n_out = local_mean(outer)
    keep = outline & (n_in > 0) & (n_out > 0)
    return np.abs(mean_in - mean_out)[keep]


def contrast_summary(steps: np.ndarray) -> dict[str, float]:
    """The median and the 10th percentile of an image's outline steps (:func:`outline_steps`)."""
    if not len(steps):
        return {"step_median": 0.0, "step_p10": 0.0}
    return {"step_median": round(float(np.median(steps)), 4), "step_p10": round(float(np.percentile(steps, 10)), 4)}


__all__ = ["Reference", "contrast_summary", "flip_map", "flip_summary", "outline_steps", "psnr_db",
           "reference_mse", "srgb_luminance", "tone_mapped_mse"]
