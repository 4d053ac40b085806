"""The kernels run without numba's reference-counting runtime (``tracked_env.jit``): the option must still be
honoured by the installed numba (a kernel that allocates must fail to compile, not silently allocate)."""
import numpy as np
import pytest
from numba.core.errors import NumbaError

from tracked_env import jit


def test_kernels_compile_without_nrt_so_allocation_is_rejected():
    @jit.numba.njit(**{**jit._OPTS, "cache": False})
    def allocates(n):
        return np.empty(n).sum()

    with pytest.raises(NumbaError):
        allocates(3)


def test_kernels_without_nrt_still_take_views_and_write_in_place():
    @jit.numba.njit(**{**jit._OPTS, "cache": False})
    def writes(a):
        v = a[2:5].reshape((3, 1))
        for i in range(3):
            v[i, 0] = i + 1.0
        return a[2] + a[4]

    a = np.zeros(6)
    assert writes(a) == 4.0
    np.testing.assert_array_equal(a, [0, 0, 1, 2, 3, 0])
