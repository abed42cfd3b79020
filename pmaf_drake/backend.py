"""The one rule that chooses between a compiled (numba) kernel and its numpy reference.

Every numeric kernel of the package exists twice: a numpy version that reads like the equations and
a numba version of the same arithmetic as scalar loops. numba is a dependency (``pyproject.toml``),
so the compiled kernels always exist; the choice is made by configuration:

* ``'auto'``: the compiled kernel, unless it does not cover the configuration (then the numpy one);
* ``'numba'``: the compiled kernel, or a ``ValueError`` naming what it does not cover;
* ``'numpy'``: the numpy reference.

The numpy references have two roles, stated where each lives. All of them are the test oracle of
their compiled kernel (the tests run both and compare). The controller's numpy step is also the real
fallback for the configurations its kernel does not cover (``control.kernel.kernel_supports``); the
planner's and the clearance guard's numpy versions cover the same configurations as their kernels,
so for them ``'numpy'`` is chosen only explicitly (tests, ``benchmark.planner_speed --backend numpy``).

``njit`` is the decorator every kernel module compiles with; ``njit_parallel`` and ``prange`` build
the planner's multi-threaded rollout.
"""
from __future__ import annotations

import numba

BACKENDS = ("auto", "numpy", "numba")

prange = numba.prange


def njit(f=None, **options):
    """``numba.njit`` with the package's options: cached on disk, no fastmath (the compiled kernels
    must match the numpy references to rounding), numpy's error model (division by zero gives inf or
    nan as in numpy, no exception), and ``nogil`` (a rollout may run in a worker thread beside the
    simulation, planning/speculation.py). ``@njit`` or ``njit(f)``; keyword options override."""
    opts = dict(cache=True, fastmath=False, error_model="numpy", nogil=True)
    opts.update(options)
    if f is None:
        return lambda g: numba.njit(**opts)(g)
    return numba.njit(**opts)(f)


def njit_parallel(f):
    """``f`` compiled with ``parallel=True`` (``prange`` loops run on all cores)."""
    return njit(f, parallel=True)


def choose(requested: str, what: str, unsupported: str = "") -> str:
    """'numba' or 'numpy' for a kernel of ``what`` (e.g. 'controller.backend') asked for as
    ``requested``; ``unsupported`` is why the compiled kernel cannot run this configuration ('' when
    it can)."""
    if requested not in BACKENDS:
        raise ValueError(f"{what}: must be 'auto', 'numpy' or 'numba', got {requested!r}")
    if requested == "numba" and unsupported:
        raise ValueError(f"{what} 'numba': {unsupported}; use backend 'auto' or 'numpy'")
    if requested == "numpy" or unsupported:
        return "numpy"
    return "numba"
