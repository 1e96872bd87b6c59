"""Start-up behaviour of the kernels' numba setup (``granrheo.dem._jit``)."""

import subprocess
import sys

_CHILD = r"""
import sys
import numpy as np
from numba import njit
import granrheo.dem._jit  # noqa: F401 (what the engine's modules import first)

@njit
def total(a):
    s = 0.0
    for v in a:
        s += v
    return s

assert total(np.ones(3)) == 3.0
assert "scipy.linalg" not in sys.modules, "compiling a kernel imported scipy.linalg"
import scipy.linalg  # the finder of _jit is gone: the usual import works

@njit
def dot(a, b):
    return np.dot(a, b)

assert dot(np.ones(3), np.arange(3.0)) == 3.0  # BLAS calls in jitted code still compile (and import scipy)
print("ok")
"""


def test_a_kernel_loads_without_importing_scipy_linalg():
    """numba's BLAS probe (``numba.np.arraymath`` imports ``scipy.linalg`` at the first compile or cache load)
    is answered without the import, and linear algebra in jitted code still works afterwards."""
    res = subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().endswith("ok")
