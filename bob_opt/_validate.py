"""Argument checks shared by the public functions: finite values, known shapes."""

from __future__ import annotations

import numpy as np

from bob_opt.errors import InputError


def finite_array(value, name: str, last_dim: int | None = None) -> np.ndarray:
    """``value`` as a float array, checked finite and (optionally) of shape (..., last_dim).

    Raises:
        InputError: naming ``name`` when the value is not numeric, not finite, or
            wrongly shaped.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(name, f"expected numbers, got {value!r}") from None
    if last_dim is not None and (arr.ndim == 0 or arr.shape[-1] != last_dim):
        raise InputError(name, f"expected shape (..., {last_dim}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(name, "contains NaN or inf")
    return arr


def finite_scalar(value, name: str) -> float:
    arr = finite_array(value, name)
    if arr.ndim != 0:
        raise InputError(name, f"expected a scalar, got shape {arr.shape}")
    return float(arr)
