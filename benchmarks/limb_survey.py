"""Where each character's limbs leave its trunk, and what they are made of.

For every character of the shared data (``quality_rig.CHARACTERS``), rigs it
(``usdrig.rig.build.rig_model``, without the elbows: the parts as the model
has them) and prints one row per *limb's first joint*:
a joint off the mirror plane, not the root, whose parent holds a component on
the plane (the trunk). For that joint it reports the largest of its
components that touch the parent (contact edges): the component's side of
the plane, its elongation (longest over second-longest principal extent of
its vertices), its longest extent in % of the model height, how much of that
extent runs along the facing axis and along the up axis (|cos| of the
angle), whether the joint's subtree reaches the ground, how many joints hang
below it, and that component's share of the joint's surface. With
``--clips``, each row also says which clip joint the main job (with the
elbows: the upper arm where an arm is cut) gives the joint for each clip.

It measures the questions the limb rules turn on: is a one-part arm long
and thin enough to bend at an elbow (a block arm is not), does a limb reach
forward (a gun barrel) or sideways and down (an arm at rest), and does an
arm's first joint take the clip's clavicle or its upper arm. docs/rigging.md
("Where models fall short") and docs/mapping.md hold what it printed.

Run: ``python benchmarks/limb_survey.py [--data DIR] [--models A.glb ...] [--clips walk.bvh ...]``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from benchdata import default_data_dir
from quality_rig import CHARACTERS

from usdrig.api import rig
from usdrig.io import load_scene
from usdrig.rig.build import RigOptions, rig_model
from usdrig.rig.components import split
from usdrig.rig.elbows import limb_first_parts
from usdrig.rig.rigged import grounded_joints
from usdrig.rig.symmetry import sides_twins_and_plane

COLUMNS = (
    "model",
    "joint",
    "side",
    "elongation",
    "length_pct",
    "facing_cos",
    "up_cos",
    "grounded",
    "joints_below",
    "area_share",
)


def limb_rows(path: Path) -> list[dict]:
    """One row per limb's first joint of the model at *path* (see the module doc)."""
    # the arms as the model has them: before the rig cuts them at the elbow
    res = rig_model(split(load_scene(path)), RigOptions(elbows=False))
    r, s, g = res.rig, res.samples, res.graph
    m = r.model
    lo, hi = m.scene.bbox
    up = 2 if m.scene.up_axis == "Z" else 1
    height = float(hi[up] - lo[up]) or 1.0
    limbs, axis, _mid = limb_first_parts(r, s, g)
    if axis < 0:
        return []
    side = sides_twins_and_plane(s.centroid, s.area, s.diagonal)[0]
    facing = ({0, 1, 2} - {axis, up}).pop()
    parents = r.joint_parents
    below_ground = grounded_joints(r).copy()
    for j in range(r.n_joints - 1, 0, -1):
        below_ground[parents[j]] |= below_ground[j]
    rows = []
    for j, a in limbs:
        pts = m.scene.points[np.unique(m.scene.triangles[m.tri_component == a])]
        c = pts - pts.mean(axis=0)
        _w, v = np.linalg.eigh(c.T @ c)
        ext = np.ptp(c @ v, axis=0)
        order = np.argsort(ext)[::-1]
        longest = v[:, order[0]]
        own = s.area[r.component_joint == j].sum()
        rows.append(
            {
                "model": path.name,
                "joint": r.joint_names[j],
                "side": int(side[a]),
                "elongation": round(float(ext[order[0]] / max(ext[order[1]], 1e-12)), 2),
                "length_pct": round(100 * float(ext[order[0]]) / height, 1),
                "facing_cos": round(abs(float(longest[facing])), 2),
                "up_cos": round(abs(float(longest[up])), 2),
                "grounded": bool(below_ground[j]),
                "joints_below": int((parents == j).sum()),
                "area_share": round(float(s.area[a] / own), 2) if own > 0 else 0.0,
            }
        )
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=default_data_dir())
    ap.add_argument("--models", nargs="*", default=None, help="only these model file names")
    ap.add_argument("--clips", nargs="*", default=(), help="clip file names in motion/clips")
    ap.add_argument("--json", type=Path, help="also write the rows as JSON")
    args = ap.parse_args()
    manifest = json.loads((args.data / "meshes" / "manifest.json").read_text())
    want = set(args.models or CHARACTERS)
    files = [args.data / e["file"] for e in manifest["models"] if Path(e["file"]).name in want]
    if not files:
        print(f"limb_survey: no model of {sorted(want)} in {args.data}", file=sys.stderr)
        return 2
    clips = [args.data / "motion" / "clips" / c for c in args.clips]
    cols = list(COLUMNS) + [c.stem for c in clips]
    print("| " + " | ".join(cols) + " |")
    print("|" + " --- |" * len(cols))
    out = []
    for f in files:
        rows = limb_rows(f)
        for c in clips:
            res = rig(f, c, validate=False, hooks=False)
            names = dict(zip(res.rig.joint_names, res.mapping.source_names, strict=True))
            for row in rows:
                row[c.stem] = names.get(row["joint"], "")
        for row in rows:
            print("| " + " | ".join(str(row.get(k, "")) for k in cols) + " |")
        out += rows
    if args.json:
        args.json.write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
