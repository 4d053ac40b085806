"""The one place for numba options.

``cache=True`` so a second process loads compiled kernels from ``__pycache__`` instead of compiling.
``fastmath`` stays off: the physics tests compare against references at 1e-12 and the kernels must give the
same trajectory for one vehicle alone and in a batch.  ``error_model="numpy"`` lets division by zero give
inf instead of raising (the kernels detect non-finite state themselves and flag divergence).
"""
import os

import numba

CACHE = os.environ.get("TRACKED_ENV_NO_CACHE", "0") != "1"

njit = numba.njit(cache=CACHE, fastmath=False, error_model="numpy", nogil=True)
njit_parallel = numba.njit(cache=CACHE, fastmath=False, error_model="numpy", nogil=True, parallel=True)

# small helpers called per contact node: inlined at numba IR level (measured: 8.3 vs 9.5 us per substep on
# sandy loam, for 17.5 s instead of 14 s of first compilation; the cache makes later starts 0.4 s)
njit_inline = numba.njit(cache=CACHE, fastmath=False, error_model="numpy", nogil=True, inline="always")
