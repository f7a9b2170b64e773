"""Optional compilation of numeric kernels with numba, for the batch simulator.

The daemon runs its kernels as the wheel built them: compiled ahead of time by
Cython where a kernel module has a ``.pxd`` (README, "The ECU build"), else
plain Python/numpy (the ECU install has no numba: ``pip install pals`` is the
daemon alone). The batch simulator runs thousands of
closed-loop periods per second and installs numba with the ``sim`` extra; there
the *same* kernel functions are compiled. ``compiled(fn)`` returns numba's
compiled version of ``fn`` when numba is importable, else ``fn`` itself, so a
caller asking for speed still runs, only slower; a function that is already
compiled (a Cython extension's) is returned as it is.

Kernels written for this are numpy-style (array expressions, ``@``, scalar
indexing) so that they are fast enough interpreted too, and use nothing numba
cannot compile.
"""

from __future__ import annotations

import types
from functools import cache


@cache
def compiled(fn, helpers: tuple = ()):
    """numba's ``njit`` of ``fn`` (cached on disk, NumPy's floating-point error
    semantics: NaN and infinity propagate, nothing raises), or ``fn`` without numba.
    ``helpers``: the module-level functions ``fn`` calls, compiled with it (numba
    cannot call an interpreted function), callees first: each helper may call
    those before it; ``fn``'s own module is left as it is."""
    if not isinstance(fn, types.FunctionType):      # compiled ahead of time (the wheel's Cython extension)
        return fn
    try:
        from numba import njit
    except ImportError:
        return fn
    if helpers:
        namespace = dict(fn.__globals__, **{h.__name__: compiled(h, helpers[:k]) for k, h in enumerate(helpers)})
        fn = types.FunctionType(fn.__code__, namespace, fn.__name__, fn.__defaults__, fn.__closure__)
    return njit(cache=True, error_model="numpy")(fn)
