"""Image metrics shared by the render benchmarks: references, their noise, and PSNR.

Images are ``(h, w, 4)`` linear RGBA (as :attr:`vaserender.render.mitsuba.RenderedImage.rgba`),
compared once tone-mapped as they are written to the PNG
(:func:`vaserender.render.mitsuba.tone_mapped`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from vaserender.render.mitsuba import tone_mapped


def tone_mapped_mse(a: np.ndarray, b: np.ndarray) -> float:
    """Mean squared difference of two ``(h, w, 4)`` linear images once tone-mapped."""
    return float(np.mean((tone_mapped(a).astype(np.float64) - tone_mapped(b)) ** 2))


@dataclasses.dataclass(frozen=True, kw_only=True)
class Reference:
    """A converged image and how noisy it still is.

    ``halves``: ``(2, h, w, 4)`` linear means of the even and of the odd passes.
    ``image`` is their mean; ``noise_mse`` estimates the tone-mapped mean squared
    error of ``image`` against the noise-free image: the two halves are independent,
    each twice as noisy as the whole, so ``MSE(half0, half1) = 4 * noise_mse``.
    """

    halves: np.ndarray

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


__all__ = ["Reference", "psnr_db", "reference_mse", "tone_mapped_mse"]
