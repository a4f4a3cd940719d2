"""usdrig: automatic rigging and animation of multi-part 3D models, written as UsdSkel.

The packages are the pipeline's stages, and data flows one way through them
(``docs/architecture.md``)::

    io -> rig -> motion -> usd        checks reads stages only

:mod:`usdrig.io` reads a model into a Scene and a clip into a Motion;
:mod:`usdrig.rig` makes a Rig of the Scene; :mod:`usdrig.motion` maps and
retargets the clip onto the Rig, giving an Animation; :mod:`usdrig.usd` writes
them as UsdSkel; :mod:`usdrig.checks` validates stages. :mod:`usdrig.api` runs
the whole, :mod:`usdrig.cli` is the command line.
"""

from __future__ import annotations

from usdrig.core.version import __version__

# USD reads schema plugins once, when its schema registry is first used, so
# usdrig's codeless schemas are registered as soon as usdrig is imported.
from usdrig.usd import schema as _schema

_schema.register()

__all__ = ["__version__"]
