"""Construction-time checks for params dataclasses.

``flax.struct`` dataclasses are rebuilt on every pytree unflatten, so ``__post_init__``
also sees tracers, batched arrays and placeholder objects inside ``jit``/``vmap``.  These
helpers check only values that are concrete (Python numbers, numpy arrays, committed jax
arrays) and let everything else through, so a bad value is caught where a user wrote it
and the checks cost nothing inside compiled code.
"""

from __future__ import annotations

import jax
import numpy as np


def concrete(value):
    """Return ``value`` as a numpy array if it is concrete, else ``None``."""
    if isinstance(value, (bool, int, float, np.ndarray, np.generic)):
        return np.asarray(value)
    if isinstance(value, jax.Array) and not isinstance(value, jax.core.Tracer):
        try:
            return np.asarray(value)
        except Exception:  # deleted or non-addressable buffers: not ours to check
            return None
    return None


def _fail(owner: str, name: str, value, allowed: str):
    raise ValueError(f"{owner}.{name}={value!r} is invalid: {allowed}")


def finite(owner: str, name: str, value):
    arr = concrete(value)
    if arr is not None and arr.dtype.kind in "fiub" and not np.all(np.isfinite(arr)):
        _fail(owner, name, value, "must be finite (no NaN or inf)")


def positive(owner: str, name: str, value):
    finite(owner, name, value)
    arr = concrete(value)
    if arr is not None and not np.all(arr > 0):
        _fail(owner, name, value, "must be > 0")


def non_negative(owner: str, name: str, value):
    finite(owner, name, value)
    arr = concrete(value)
    if arr is not None and not np.all(arr >= 0):
        _fail(owner, name, value, "must be >= 0")


def in_range(owner: str, name: str, value, low, high, *, low_open=False, high_open=False):
    finite(owner, name, value)
    arr = concrete(value)
    if arr is None:
        return
    ok_low = np.all(arr > low) if low_open else np.all(arr >= low)
    ok_high = np.all(arr < high) if high_open else np.all(arr <= high)
    if not (ok_low and ok_high):
        lb = "(" if low_open else "["
        hb = ")" if high_open else "]"
        _fail(owner, name, value, f"must lie in {lb}{low}, {high}{hb}")


def all_finite_fields(obj, owner: str):
    """Check every numeric dataclass field of ``obj`` for NaN/inf."""
    import dataclasses

    for f in dataclasses.fields(obj):
        finite(owner, f.name, getattr(obj, f.name))


def integers(owner: str, obj, names, minimum: int = 1):
    """Each ``obj.<name>`` must be a Python integer >= ``minimum`` (shape/count fields)."""
    for name in names:
        v = getattr(obj, name)
        if not isinstance(v, int) or isinstance(v, bool) or v < minimum:
            raise ValueError(f"{owner}.{name}={v!r} is invalid: must be an integer >= {minimum}")
