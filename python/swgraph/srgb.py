"""The sRGB transfer function (IEC 61966-2-1) on numpy arrays, for code that makes or reads 8-bit frames
outside the engine (the engine's own conversions go through OpenColorIO)."""
import numpy as np


def encode(linear):
    """Scene-linear values in [0, 1] (clipped) -> sRGB-encoded values in [0, 1]."""
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def decode(encoded):
    """sRGB-encoded values in [0, 1] -> scene-linear."""
    e = np.asarray(encoded, dtype=np.float64)
    return np.where(e <= 0.04045, e / 12.92, ((e + 0.055) / 1.055) ** 2.4)
