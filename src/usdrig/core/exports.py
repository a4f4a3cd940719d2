"""Package exports loaded on first use (PEP 562), so that importing a package is cheap.

Each stage package names what it gives in its ``__init__``; importing
``usdrig`` (which registers the schemas) or running ``usdrig check`` must not
load the rigging and retargeting code, scipy and networkx with it. A package
declares its exports with :func:`lazy_exports`; the names are imported from
their modules the first time they are asked for, then cached in the package.
Type checkers see the same names through the package's ``TYPE_CHECKING``
imports.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

__all__ = ["lazy_exports"]


def lazy_exports(
    package: str, exports: dict[str, str]
) -> tuple[list[str], Callable[[str], object], Callable[[], list[str]]]:
    """``(__all__, __getattr__, __dir__)`` for *package* exporting ``{name: module}``."""
    namespace = importlib.import_module(package).__dict__

    def __getattr__(name: str) -> object:
        module = exports.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(exports))

    return sorted(exports), __getattr__, __dir__
