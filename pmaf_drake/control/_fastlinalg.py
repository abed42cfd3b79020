"""Small-matrix inverse for the 1 kHz path without numpy.linalg's per-call Python overhead.

`numpy.linalg.inv` spends most of its ~10 µs on type checks and an `errstate` context for a 3x3 or
6x6 matrix; the underlying gufunc takes ~3 µs. `inv_small` calls the gufunc directly when numpy
provides it (numpy >= 1.x keeps it in `numpy.linalg._umath_linalg`) and falls back to the public
function otherwise. A singular matrix gives non-finite entries instead of an exception; callers
check `isfinite` and fall back to a rank-revealing path .
"""
from __future__ import annotations

import warnings

import numpy as np

# A singular matrix is an expected, handled case here (callers fall back); keep numpy quiet about
# it for calls made from this module only.
warnings.filterwarnings("ignore", message="invalid value encountered in inv", category=RuntimeWarning,
                        module=__name__)

try:  # pragma: no cover - depends on the numpy build
    from numpy.linalg import _umath_linalg as _ul

    _raw_inv = _ul.inv
    _raw_inv(np.eye(2))
except Exception:  # pragma: no cover
    _raw_inv = None


def inv_small(a: np.ndarray) -> np.ndarray:
    """Inverse of a small float64 square matrix; non-finite entries when it is singular."""
    if _raw_inv is not None:
        return _raw_inv(a)  # (an errstate context would cost more than the inverse)
    try:
        return np.linalg.inv(a)
    except np.linalg.LinAlgError:
        return np.full_like(a, np.nan)
