"""The sRGB transfer function (IEC 61966-2-1) on numpy arrays, for code that makes or reads 8-bit frames
outside the engine (the engine's own conversions go through OpenColorIO)."""
import numpy as np


def encode(linear):
    """Scene-linear values in [0, 1] (clipped) -> sRGB-encoded values in [0, 1]."""
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


_TABLE8 = None


def encode8(linear):
    """Scene-linear values -> 8-bit sRGB through a 4096-entry table (a frame for a model or a preview: fast,
    within a table step of encode())."""
    global _TABLE8
    if _TABLE8 is None:
        _TABLE8 = np.clip(np.round(encode((np.arange(4096) + 0.5) / 4096) * 255), 0, 255).astype(np.uint8)
    return np.ascontiguousarray(_TABLE8[np.clip(linear * 4096, 0, 4095).astype(np.int32)])


def decode(encoded):
    """sRGB-encoded values in [0, 1] -> scene-linear."""
    e = np.asarray(encoded, dtype=np.float64)
    return np.where(e <= 0.04045, e / 12.92, ((e + 0.055) / 1.055) ** 2.4)
