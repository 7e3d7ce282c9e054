"""Compiled kernels of the per-tick scalar code (numba), beside the readable Python.

Batch mode's tick is a few Pinocchio calls and a great many small numpy operations and
Python calls on six- and eight-element vectors; those cost far more than the arithmetic in
them. The kernels here do that arithmetic in one compiled call a block: the CLIK's
damped least-squares rate (:mod:`.clik_fast`), the RK4 stages of the multibody plant
(:mod:`.rk4_fast`), the quadrotor controller's step and the arm's joint loops
(:mod:`.loops_fast`), the mixer's rotor speeds (:mod:`.mixer_fast`). The readable Python
(clik.py, plant.py, control/) stays the reference; the blocks take a kernel when
:data:`ENABLED` is true at their construction, and tests/test_kernels.py checks that the
two agree over whole runs. The node graph builds the same blocks, so graph and batch
still compute the same numbers bit for bit.

Rules the kernels keep: no fast-math; every operation the reference's, in its order
(``max``/``min`` as Python's builtins); no BLAS (its sums are in another order); what a
kernel calls in the same file (numba's cache tracks the kernel's own file only); few
functions and no index constants passed as arguments (numba compiles a specialisation
per literal: the compile time of a fresh clone grows with both).

``UAM_KERNELS=0`` in the environment turns the kernels off (the reference runs); so does a
missing numba. Compiled code is cached (numba ``cache=True``) beside these files in
``__pycache__``, or, where that is not writable, in numba's user-wide cache
(``NUMBA_CACHE_DIR`` overrides both): the first run of a fresh clone compiles them once,
every later process loads them from the cache. Measured (CPU time of the process, so
without the other load of a shared machine): importing numba 0.55 s, compiling the kernels
about 6 s (the first run only: 2.3 s for the CLIK and RK4, about 3.7 s more for the
controllers and the mixer), loading them from the cache about 0.5 s (every process that
builds a block; docs/sweeps.md).
"""

from __future__ import annotations

import os

_numba = None
if os.environ.get('UAM_KERNELS', '1') != '0':  # off: numba is not even imported (0.5 s)
    try:  # numba is a pinned requirement; without it the reference Python runs
        import numba as _numba
    except ImportError:  # pragma: no cover - exercised only without numba
        _numba = None

ENABLED = _numba is not None


def jit(fn):
    """Compile ``fn`` with numba (no fast-math: IEEE arithmetic, no reassociation), cached.

    :param fn: a function of floats and float64 arrays.
    :return: the compiled dispatcher, or ``fn`` itself without numba.
    """
    if _numba is None:  # pragma: no cover
        return fn
    return _numba.njit(cache=True, nogil=True, error_model='numpy')(fn)
