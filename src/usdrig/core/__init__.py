"""The base layer every stage stands on: rotation maths, USD name rules, the version.

Takes nothing and gives plain functions over numpy arrays and strings
(:mod:`~usdrig.core.rotations`, :mod:`~usdrig.core.names`), usdrig's version
(:mod:`~usdrig.core.version`) and the lazy package exports the stage packages
use (:mod:`~usdrig.core.exports`). Nothing here imports ``pxr`` or another
usdrig package except :mod:`usdrig.errors` and :mod:`usdrig.tolerances`.
"""
