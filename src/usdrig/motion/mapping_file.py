"""Mapping files: a :class:`~usdrig.motion.mapping.JointMapping` as JSON a person can edit.

``--mapping-out MAP.json`` writes the mapping (``"joints": {rig joint: clip
joint}``, the joints the limits held back under ``"joint_limits"``);
``--mapping MAP.json`` reads it back, and the joints it lists override the
automatic mapping (``docs/mapping.md`` describes the format).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from usdrig.errors import InputError
from usdrig.motion.mapping import JointMapping
from usdrig.motion.retarget import JOINT_LIMIT_MODES

__all__ = [
    "MAPPING_FORMAT",
    "MAPPING_VERSION",
    "MappingFile",
    "apply_overrides",
    "mapping_to_json",
    "read_mapping_file",
]

MAPPING_FORMAT = "usdrig-mapping"
MAPPING_VERSION = 1


def mapping_to_json(
    mapping: JointMapping,
    *,
    model: str = "",
    motion: str = "",
    limited: tuple[str, ...] = (),
    held: dict[str, tuple[float, float]] | None = None,
    modes: dict[str, str] | None = None,
) -> str:
    """The mapping as JSON a person can read and edit (sorted keys, one joint per line).

    *limited* names the joints the joint limits held back; the file lists them
    under ``"joint_limits"`` with the rule that held them (*modes*: {joint: rule},
    ``"geometry"`` where not given), for a person to set to ``"none"``.
    *held* says by how much: {joint: (the most degrees cut from its turn, the
    share of frames cut)}, listed under ``"held_back"`` (information only).
    """
    doc = {
        "format": MAPPING_FORMAT,
        "version": MAPPING_VERSION,
        "model": model,
        "motion": motion,
        "about": 'joints: rig joint -> animation joint that drives it ("" = follows its '
        "parent). joint_limits: rig joint -> geometry (turns only as far as its parts do "
        "not lift off its parent's), meeting-points (only as far as the points where they "
        "meet stay together) or none (turns as the clip says); listed: the joints the limits "
        "held back, unlisted joints take --joint-limits; held_back says by how much (the "
        "most degrees the limits cut from the joint's turn, the share of frames they cut). "
        "Edit a value and pass the file back with --mapping. limbs: each rig branch (by "
        "its leaf joint), the clip branch it follows (motion_leaf) and the next best "
        "ones with their costs (alternatives); put an alternative's motion_leaf in "
        "motion_leaf to map that limb onto it.",
        "joints": {r: s for r, s in zip(mapping.rig_joints, mapping.source_names, strict=True)},
        "joint_limits": {r: (modes or {}).get(r, "geometry") for r in limited},
        "held_back": {
            r: {"max_degrees": round(d, 2), "frames": round(share, 4)}
            for r, (d, share) in (held or {}).items()
        },
        "limbs": [
            {
                "rig_leaf": b.rig_leaf,
                "motion_leaf": b.motion_leaf,
                "cost": round(b.cost, 6),
                "kept": b.kept,
                "alternatives": [
                    {"motion_leaf": leaf, "cost": round(q, 6)} for leaf, q in b.alternatives
                ],
            }
            for b in mapping.branches
        ],
    }
    return json.dumps(doc, indent=2) + "\n"


@dataclass(frozen=True)
class MappingFile:
    """What a mapping file says, checked against both skeletons."""

    joints: dict[str, str]  # rig joint -> animation joint that drives it, "" = none
    joint_limits: dict[str, str]  # rig joint -> a JOINT_LIMIT_MODES value (may be empty)
    limbs: dict[str, str] = field(default_factory=dict)  # rig leaf -> animation leaf


def read_mapping_file(
    path: str | os.PathLike[str], rig_joints: tuple[str, ...], motion_joints: tuple[str, ...]
) -> MappingFile:
    """Read a mapping file: its joints and its optional per-joint joint limits.

    Raises
    ------
    InputError
        Unreadable JSON, wrong format, a joint that is in neither skeleton, or a
        joint limit other than geometry or none.
    """
    p = Path(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise InputError("mapping file not found", file=p, hint="check the path") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read the mapping file: {exc}", file=p) from exc
    except json.JSONDecodeError as exc:
        raise InputError(
            f"not JSON: {exc.msg}",
            file=p,
            where=f"line {exc.lineno}, column {exc.colno}",
            hint="fix the syntax, or write a new file with --mapping-out",
        ) from exc
    if not isinstance(doc, dict) or doc.get("format") != MAPPING_FORMAT:
        raise InputError(
            f'not a usdrig mapping file (expected "format": "{MAPPING_FORMAT}")',
            file=p,
            hint="write one with --mapping-out and edit it",
        )
    if doc.get("version") != MAPPING_VERSION:
        raise InputError(
            f"mapping file version {doc.get('version')!r} is not supported "
            f"(this usdrig reads version {MAPPING_VERSION})",
            file=p,
            hint="write a new one with --mapping-out",
        )
    joints = doc.get("joints")
    if not isinstance(joints, dict):
        raise InputError('"joints" must be an object {rig joint: animation joint}', file=p)
    rig_set, motion_set = set(rig_joints), set(motion_joints)
    out: dict[str, str] = {}
    for r, s in joints.items():
        if r not in rig_set:
            raise _unknown_rig_joint(p, "joints", r, rig_joints)
        if not isinstance(s, str) or (s and s not in motion_set):
            raise InputError(
                f"animation joint {s!r} is not in the motion's skeleton",
                file=p,
                where=f'"joints" / {r!r}',
                hint=f'use "" (follow the parent) or one of {", ".join(motion_joints[:4])}, ...',
            )
        out[r] = s
    limits = doc.get("joint_limits", {})
    if not isinstance(limits, dict):
        raise InputError(
            '"joint_limits" must be an object {rig joint: "geometry", "meeting-points" or "none"}',
            file=p,
        )
    for r, mode in limits.items():
        if r not in rig_set:
            raise _unknown_rig_joint(p, "joint_limits", r, rig_joints)
        if mode not in JOINT_LIMIT_MODES:
            raise InputError(
                f"joint limit {mode!r} is not geometry, meeting-points or none",
                file=p,
                where=f'"joint_limits" / {r!r}',
                hint='use "geometry", "meeting-points" or "none"',
            )
    limbs: dict[str, str] = {}
    entries = doc.get("limbs", [])
    if not isinstance(entries, list):
        raise InputError('"limbs" must be a list of {"rig_leaf", "motion_leaf"} objects', file=p)
    for k, entry in enumerate(entries):
        leaf = entry.get("rig_leaf") if isinstance(entry, dict) else None
        chosen = entry.get("motion_leaf") if isinstance(entry, dict) else None
        if not isinstance(leaf, str) or not isinstance(chosen, str):
            raise InputError(
                'a limb needs "rig_leaf" and "motion_leaf" strings', file=p, where=f'"limbs"[{k}]'
            )
        if leaf not in rig_set:
            raise _unknown_rig_joint(p, "limbs", leaf, rig_joints)
        if chosen and chosen not in motion_set:
            raise InputError(
                f"animation joint {chosen!r} is not in the motion's skeleton",
                file=p,
                where=f'"limbs"[{k}] / "motion_leaf"',
                hint="use one of the limb's alternatives, or a leaf joint of the clip",
            )
        limbs[leaf] = chosen
    return MappingFile(out, dict(limits), limbs)


def _unknown_rig_joint(p: Path, key: str, name: str, rig_joints: tuple[str, ...]) -> InputError:
    return InputError(
        f"rig joint {name!r} is not in this rig ({len(rig_joints)} joints, e.g. "
        f"{', '.join(rig_joints[:3])})",
        file=p,
        where=f'"{key}" / {name!r}',
        hint="the rig's joint names are in a file written by --mapping-out",
    )


def apply_overrides(
    mapping: JointMapping, overrides: dict[str, str], left: frozenset[str] = frozenset()
) -> JointMapping:
    """The mapping with the file's joints replaced; joints the file does not list stay.

    *left*: joints the file lists but that keep the mapping as it is (their line
    is what the tool wrote, and a limb edit moved them); they are not reported
    as missing.
    """
    index = {n: i for i, n in enumerate(mapping.motion_joints)}
    source = mapping.source.copy()
    origin = list(mapping.origin)
    for k, name in enumerate(mapping.rig_joints):
        if name in overrides and name not in left:
            s = overrides[name]
            source[k] = index[s] if s else -1
            origin[k] = "file"
    missing = [n for n in mapping.rig_joints if n not in overrides]
    notes = mapping.notes
    if missing:
        notes = (
            *notes,
            f"mapping file lists {len(overrides) - len(left & set(overrides))} of "
            f"{len(mapping.rig_joints)} joints; "
            f"the other {len(missing)} keep the automatic mapping (e.g. {missing[0]})",
        )
    return JointMapping(
        mapping.rig_joints, mapping.motion_joints, source, tuple(origin), mapping.branches, notes
    )
