"""The rigging stage: a Scene in, a Rig out (the paper's sections 3.1-3.3).

Takes a :class:`~usdrig.io.scene.Scene` (from :mod:`usdrig.io`) and gives
:class:`~usdrig.rig.components.Model` (the scene split into components,
:func:`split`), :class:`~usdrig.rig.sampling.Samples`,
:class:`~usdrig.rig.contact.ContactGraph`, and the :class:`~usdrig.rig.rigged.Rig`
that :func:`rig_model` builds from them: a joint tree over the components,
each bound rigidly to one joint, with its pivot where its parts meet its
parent's. Joint limits (:mod:`~usdrig.rig.attachment`) come from the same
geometry. numpy, scipy and networkx only: no ``pxr``, nothing of the clip.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from usdrig.core.exports import lazy_exports

if TYPE_CHECKING:
    from usdrig.rig.build import RigOptions, RigResult, rig_model
    from usdrig.rig.components import MODES, Model, split
    from usdrig.rig.contact import ContactGraph, contact_graph
    from usdrig.rig.ground import Ground, attach, find_ground, without
    from usdrig.rig.limbs import LimbSplit, find_limbs, split_limbs
    from usdrig.rig.rigged import Rig, rest_translations
    from usdrig.rig.sampling import Samples, sample_components

__all__, __getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "MODES": "usdrig.rig.components",
        "Model": "usdrig.rig.components",
        "split": "usdrig.rig.components",
        "Samples": "usdrig.rig.sampling",
        "sample_components": "usdrig.rig.sampling",
        "ContactGraph": "usdrig.rig.contact",
        "contact_graph": "usdrig.rig.contact",
        "Ground": "usdrig.rig.ground",
        "find_ground": "usdrig.rig.ground",
        "without": "usdrig.rig.ground",
        "attach": "usdrig.rig.ground",
        "LimbSplit": "usdrig.rig.limbs",
        "split_limbs": "usdrig.rig.limbs",
        "find_limbs": "usdrig.rig.limbs",
        "Rig": "usdrig.rig.rigged",
        "rest_translations": "usdrig.rig.rigged",
        "RigOptions": "usdrig.rig.build",
        "RigResult": "usdrig.rig.build",
        "rig_model": "usdrig.rig.build",
    },
)
