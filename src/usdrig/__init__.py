"""usdrig: automatic rigging and animation of multi-part 3D models, written as UsdSkel."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("usdrig")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0+unknown"

# USD reads schema plugins once, when its schema registry is first used, so
# usdrig's codeless schemas are registered as soon as usdrig is imported.
from usdrig import schema as _schema  # noqa: E402

_schema.register()

__all__ = ["__version__"]
