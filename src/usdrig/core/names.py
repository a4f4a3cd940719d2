"""USD prim names as strings: what every stage names its joints and prims with.

USD prim names are identifiers (``[A-Za-z_][A-Za-z0-9_]*``). The rig names its
joints with them before anything is written, so the rules live here, below
every stage, as plain string functions (no ``pxr``).
"""

from __future__ import annotations

import re

__all__ = ["unique_identifiers", "valid_identifier"]

_IDENT_BAD = re.compile(r"[^A-Za-z0-9_]")


def valid_identifier(name: str, fallback: str = "_") -> str:
    """Turn *name* into a valid USD prim name (``[A-Za-z_][A-Za-z0-9_]*``)."""
    ident = _IDENT_BAD.sub("_", name) or fallback
    if ident[0].isdigit():
        ident = "_" + ident
    return ident


def unique_identifiers(names: list[str] | tuple[str, ...]) -> list[str]:
    """Valid, pairwise distinct prim names for *names*, stable in order.

    A clash after sanitising gets a numeric suffix (``Arm``, ``Arm_1``).
    """
    out: list[str] = []
    seen: set[str] = set()
    for n in names:
        base = valid_identifier(n)
        cand, k = base, 1
        while cand in seen:
            cand = f"{base}_{k}"
            k += 1
        seen.add(cand)
        out.append(cand)
    return out
