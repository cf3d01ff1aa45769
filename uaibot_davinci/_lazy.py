"""A module imported on first use: the compiled kernels load numba only when a step needs them.

``kernels = LazyModule("uaibot_davinci.robots.kernels")`` at the top of a module costs
nothing; the first ``kernels.name`` imports the module and copies its namespace into the
proxy, so that every later lookup is a plain attribute read.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["LazyModule"]


class LazyModule:
    """Stands for the module ``name`` until an attribute is first read."""

    def __init__(self, name: str) -> None:
        self.__dict__["_lazy_name"] = name

    def __getattr__(self, attr: str) -> Any:   # only called for names not yet copied
        mod = importlib.import_module(self.__dict__["_lazy_name"])
        self.__dict__.update(mod.__dict__)
        return getattr(mod, attr)

    def __repr__(self) -> str:
        return f"<lazy module {self.__dict__['_lazy_name']!r}>"
