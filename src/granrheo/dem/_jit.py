"""The one place where the numba options of the hot kernels are chosen.

``fastmath`` is restricted to flags that keep results reproducible on one
machine (fused multiply-add, no NaN/Inf or signed-zero assumptions that could
hide a blow-up from the run-time guards). Bounds checks are off and division
by zero follows numpy (no exception path in the loop).
"""

import sys

from numba import njit


class _NoScipyLinalg:
    """An import finder that refuses ``scipy.linalg`` (``_import_without_blas_probe``)."""

    @staticmethod
    def find_spec(name, path=None, target=None):
        if name == "scipy.linalg":
            raise ImportError("scipy.linalg is not imported for numba's BLAS probe (granrheo.dem._jit)")
        return None


def _import_without_blas_probe():
    """Import ``numba.np.arraymath`` with ``scipy.linalg`` refused, unless that is already imported.

    When numba loads or compiles its first kernel it imports ``numba.np.arraymath``, which probes for a BLAS
    by importing ``scipy.linalg.cython_blas``: 0.3 s of a 1 s warm start, for a library the engine never
    uses (its kernels call no ``np.dot`` or linear algebra). Refused, the probe records "no BLAS", which
    only makes ``np.convolve`` and ``np.correlate`` in jitted code use numba's own loop; ``np.dot`` and
    ``np.linalg`` in jitted code still import scipy when they are compiled, and ``import scipy.linalg``
    works as usual afterwards (the finder is removed at once)."""
    if "numba.np.arraymath" in sys.modules or "scipy.linalg" in sys.modules:
        return
    finder = _NoScipyLinalg()
    sys.meta_path.insert(0, finder)
    try:
        import numba.np.arraymath  # noqa: F401
    finally:
        sys.meta_path.remove(finder)


_import_without_blas_probe()

FASTMATH = {"contract", "arcp", "nsz"}

#: hot loops: cached on disk, compiled once per signature
hot = njit(cache=True, fastmath=FASTMATH, error_model="numpy", boundscheck=False, nogil=True)
#: loops whose rounding must not depend on how they are fused or where a chunk ends: IEEE arithmetic,
#: no contraction into fused multiply-adds. ``fastmath=False`` is given explicitly: a jitted callee
#: without it inherits the fastmath flags of the first caller it is compiled for (numba's flag
#: inheritance), and then rounds differently when called from elsewhere.
exact = njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, nogil=True)
#: the threaded variants (``run.threads > 1``): numba's parallel mode, same options as ``hot`` / ``exact``
hot_parallel = njit(cache=True, parallel=True, fastmath=FASTMATH, error_model="numpy", boundscheck=False,
                    nogil=True)
exact_parallel = njit(cache=True, parallel=True, fastmath=False, error_model="numpy", boundscheck=False,
                      nogil=True)
#: small scalar helpers, inlined at the numba IR level into the loops that call them
inline = njit(inline="always", fastmath=FASTMATH, error_model="numpy", cache=True)
#: cold helpers (setup, observers): cached, default float semantics
cold = njit(cache=True, error_model="numpy", nogil=True)


_ENTRY_CACHE: dict = {}


def specialised(dispatcher, flags: tuple, args: tuple):
    """The compiled entry point of ``dispatcher`` for the literal flag values ``flags``.

    Kernels take their feature switches as leading arguments and mark them
    with ``numba.literally``, so that each combination compiles (and is
    cached) once with only its branches. Dispatching a ``literally`` call
    costs milliseconds, so the variant's entry point is looked up once and
    called directly afterwards (microseconds). ``args`` is a full argument
    tuple used for the first (compiling) call.
    """
    key = (dispatcher, flags)
    fn = _ENTRY_CACHE.get(key)
    if fn is not None:
        return fn
    from numba.core import types

    def matches(sig):
        for tp, val in zip(sig[: len(flags)], flags):
            if not isinstance(tp, types.Literal) or tp.literal_value != val:
                return False
        return True

    found = [cres for sig, cres in dispatcher.overloads.items() if matches(sig)]
    if not found:
        # compile, or load from the disk cache, the literal signature at once: a plain call first types
        # the flags as non-literal, and that attempt runs numba's untyped passes (the IR inlining of every
        # ``inline`` helper, seconds per kernel) before ``literally`` asks for the literal retry
        sig = tuple(types.literal(v) for v in flags) + tuple(dispatcher.typeof_pyval(a) for a in args[len(flags):])
        dispatcher.compile(sig)
        found = [cres for sig, cres in dispatcher.overloads.items() if matches(sig)]
    fn = found[0].entry_point
    _ENTRY_CACHE[key] = fn
    return fn
