"""Run palsctl's numeric kernels interpreted, from their ``.py`` sources, even
where the wheel's Cython extensions are built beside them (``setup.py``: an
extension module shadows its ``.py`` on import). Call ``prefer_sources()``
before the first import of palsctl: the interpreted step that the equivalence
tests and ``benchmarks/daemon_speed.py`` compare the compiled one with. No
palsctl import here, so that it can run first."""

from __future__ import annotations

import importlib.machinery
import importlib.util
import sys
from pathlib import Path


class SourceFirst(importlib.machinery.PathFinder):
    """A path finder that answers a palsctl module found as an extension with its
    ``.py`` source beside it, when there is one."""

    @classmethod
    def find_spec(cls, name, path=None, target=None):
        spec = super().find_spec(name, path, target)
        if spec is None or not name.startswith("palsctl.") or not spec.origin or spec.origin.endswith(".py"):
            return spec
        source = Path(spec.origin).with_name(name.rsplit(".", 1)[-1] + ".py")
        if not source.exists():
            return spec
        return importlib.util.spec_from_file_location(name, str(source),
                                                      loader=importlib.machinery.SourceFileLoader(name, str(source)))


def prefer_sources() -> None:
    """Install ``SourceFirst`` ahead of the normal finders (idempotent); fails if
    a palsctl module is imported already (it would stay as it was loaded)."""
    loaded = [n for n in sys.modules if n == "palsctl" or n.startswith("palsctl.")]
    if loaded:
        raise RuntimeError(f"prefer_sources() after palsctl was imported ({', '.join(sorted(loaded)[:3])}...)")
    if SourceFirst not in sys.meta_path:
        sys.meta_path.insert(0, SourceFirst)


def interpreted(module):
    """A second copy of kernel ``module`` run by the interpreter from its ``.py``,
    whether or not its compiled extension shadows it (named
    ``<name>_interpreted``; its relative imports resolve in ``module``'s
    package): the reference a kernel's test compares the compilations with."""
    name = module.__name__.rsplit(".", 1)[-1]
    source = Path(module.__spec__.origin).with_name(name + ".py")
    loader = importlib.machinery.SourceFileLoader(name + "_interpreted", str(source))
    copy = importlib.util.module_from_spec(importlib.util.spec_from_loader(loader.name, loader))
    copy.__package__ = module.__package__
    loader.exec_module(copy)
    return copy


def kernel_kinds() -> dict[str, str]:
    """{kernel module: 'compiled' | 'interpreted'} of the palsctl kernels imported so far."""
    return {n.rsplit(".", 1)[-1]: "interpreted" if (sys.modules[n].__file__ or "").endswith(".py") else "compiled"
            for n in sorted(sys.modules) if n.startswith("palsctl.") and n.endswith("_kernel")}
