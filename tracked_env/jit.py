"""The one place for numba options.

``cache=True`` so a second process loads compiled kernels from ``__pycache__`` instead of compiling.
``fastmath`` stays off: the physics tests compare against references at 1e-12 and the kernels must give the
same trajectory for one vehicle alone and in a batch.  ``error_model="numpy"`` lets division by zero give
inf instead of raising (the kernels detect non-finite state themselves and flag divergence).

Numba bakes module-level constants (the parameter and state offsets of ``params.py`` and ``layout.py``)
into the compiled code but keys its cache only on the kernel's own source file.  The cache locators below
add a hash of every source file the kernels depend on, so a changed layout can never load a stale kernel.
"""
import hashlib
import os
from pathlib import Path

import numba
from numba.core import caching

CACHE = os.environ.get("TRACKED_ENV_NO_CACHE", "0") != "1"

_PKG = Path(__file__).resolve().parent                 # tracked_env/
# the simulator's modules, the parameter packing and every module of the package that defines kernels
_DEPS = sorted((_PKG / "sim").glob("*.py")) + [_PKG / "params.py"] + sorted(
    p for p in _PKG.glob("*.py") if p.name != "params.py" and "njit" in p.read_text())
# the points per span (an environment variable read by sim/layout.py) size the compiled kernels too
DEPS_HASH = hashlib.sha1(b"".join(p.read_bytes() for p in _DEPS)
                         + os.environ.get("TRACKED_ENV_SPAN_POINTS", "6").encode()).hexdigest()


class _DepsStampMixin:
    def get_source_stamp(self):
        return (super().get_source_stamp(), DEPS_HASH)

    @classmethod
    def from_function(cls, py_func, py_file):
        if not str(Path(py_file).resolve()).startswith(str(_PKG)):
            return None
        return super().from_function(py_func, py_file)


class _UserDirLocator(_DepsStampMixin, caching.UserProvidedCacheLocator):
    pass


class _InTreeLocator(_DepsStampMixin, caching.InTreeCacheLocator):
    pass


class _UserWideLocator(_DepsStampMixin, caching.UserWideCacheLocator):
    pass


if _UserDirLocator not in caching.CacheImpl._locator_classes:
    caching.CacheImpl._locator_classes[0:0] = [_UserDirLocator, _InTreeLocator, _UserWideLocator]

# The kernels allocate nothing (every buffer comes from the Python owner), so they run without numba's
# reference-counting runtime (``_nrt=False``): with it, every call of a helper that takes an array argument
# inside a hot loop costs an atomic incref/decref pair (measured: 11 ns instead of 2 ns per call), which made
# the substep composed of phase kernels 10-25 % slower than one monolithic function.  A kernel that tries to
# allocate (np.empty, .copy()) fails to compile with this option: allocate in Python and pass the buffer.
_OPTS = dict(cache=CACHE, fastmath=False, error_model="numpy", nogil=True, _nrt=False)
njit = numba.njit(**_OPTS)
njit_parallel = numba.njit(parallel=True, **_OPTS)

# small helpers called per contact node and the phases of the substep: inlined at numba IR level
njit_inline = numba.njit(inline="always", **_OPTS)
