"""Loading numba's machine code before a clock starts.

A ``@njit(cache=True)`` function loads its machine code from numba's cache (or
compiles it) on its first call: 20-35 ms for the batch loop's period kernel,
which inlines the whole plant model. ``simulate`` times its loop (the run's
``wall_time`` and real-time factor), so it loads its kernels first, here.
"""

from __future__ import annotations

from numba import typeof


def load(fn, *args) -> None:
    """Load (from numba's cache, else compile) the machine code of the numba
    dispatcher ``fn`` for the types of ``args``, without calling it: the
    first real call with arguments of these types then runs at once. A plain
    Python function in its place (a test's stand-in) has nothing to load."""
    if hasattr(fn, "compile"):
        fn.compile(tuple(typeof(a) for a in args))
