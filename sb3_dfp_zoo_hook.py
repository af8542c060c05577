"""
Startup hook of sb3-dfp, imported by ``sb3_dfp_zoo.pth`` (or called through ``sb3_dfp_zoo.start``)
when Python starts: it registers DFP and EnsembleDFP with the RL Zoo when, and only when, rl_zoo3
is imported. It imports nothing heavy at startup (no torch, no rl_zoo3) and never raises.
"""

import importlib.abc
import sys
import warnings
from importlib.machinery import ModuleSpec
from types import ModuleType
from typing import Any


class _RegisteringLoader(importlib.abc.Loader):
    """rl_zoo3's own loader, which registers sb3_dfp once the package is loaded."""

    def __init__(self, loader: Any) -> None:
        self.loader = loader

    def create_module(self, spec: ModuleSpec) -> ModuleType | None:
        return self.loader.create_module(spec)

    def exec_module(self, module: ModuleType) -> None:
        self.loader.exec_module(module)
        try:
            from sb3_dfp.zoo import register

            register()
        except Exception as error:  # rl_zoo3 must import whatever happens here
            warnings.warn(f"sb3_dfp could not register DFP with the RL Zoo: {error!r}", stacklevel=2)

    def __getattr__(self, name: str) -> Any:
        # Everything else (resources, file names...) is the real loader's
        return getattr(self.loader, name)


class _RLZooFinder(importlib.abc.MetaPathFinder):
    """Finds rl_zoo3 with the other finders and wraps its loader; then steps aside."""

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> ModuleSpec | None:
        if fullname != "rl_zoo3":
            return None
        sys.meta_path.remove(self)
        for finder in sys.meta_path:
            spec = finder.find_spec(fullname, path, target) if hasattr(finder, "find_spec") else None
            if spec is not None:
                if spec.loader is not None:
                    spec.loader = _RegisteringLoader(spec.loader)
                return spec
        return None


def install() -> None:
    """Watch for rl_zoo3's import (once, whichever of the .pth and .start files called this)."""
    try:
        if "rl_zoo3" not in sys.modules and not any(isinstance(finder, _RLZooFinder) for finder in sys.meta_path):
            sys.meta_path.insert(0, _RLZooFinder())
    except Exception:  # a startup hook must never stop Python from starting
        pass


install()
