"""The wheel's compiled part (everything else is in pyproject.toml): the
daemon's numeric kernels, compiled ahead of time by Cython in pure-Python mode.

Each kernel is a plain .py (the one source, which also runs interpreted and
under numba) with its C types in a .pxd beside it; the extension module built
from the pair shadows the .py on import. Compiled here, the daemon runs its
kernels as machine code without numba and without writable-executable memory
(palsctl.service's MemoryDenyWriteExecute=yes). README, "The ECU build", has
the measurements behind the choice. Needs a C compiler and the Python headers
at build time (not at run time); the wheel is then CPython- and
platform-specific (cp311-cp311-linux_x86_64, or ..._aarch64 built on or for
the ECU)."""

from Cython.Build import cythonize
from setuptools import Extension, setup

# module name: the .py it compiles (and shadows); no debug information (-g0):
# 0.3 instead of 1.6 MB on the ECU's flash; no fused multiply-add contraction
# (-ffp-contract=off: gcc contracts a*b + c by default where the target has FMA,
# e.g. aarch64, and the compiled laws then differ from the interpreted source in
# the last bit)
KERNELS = [Extension(name, [name.replace(".", "/") + ".py"], extra_compile_args=["-g0", "-ffp-contract=off"])
           for name in ("palsctl.control.input_kernel", "palsctl.estimation.kalman_kernel", "palsctl.control.law_kernel",
                        "palsctl.safety_kernel", "palsctl.bus.rx_kernel", "palsctl.runtime.cycle_kernel")]

# C semantics where they equal numpy's: no bounds or wrap-around checks (the
# callers allocate every array with its shape), IEEE division (x/0 is inf or
# NaN, as in numpy, not ZeroDivisionError)
DIRECTIVES = {"language_level": 3, "boundscheck": False, "wraparound": False, "cdivision": True,
              "initializedcheck": False}

setup(ext_modules=cythonize(KERNELS, compiler_directives=DIRECTIVES))
