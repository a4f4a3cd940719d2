"""Quality of ``usdrig rig`` against the artist rigs, measured with rigeval.

For every multi-part model of the shared manifest that has a ``gt/`` file,
runs ``usdrig rig`` (in-process), then ``../shared/tools/rigeval.py OUT --gt GT
--json`` (a separate process: it reads only the stage), and prints a Markdown
table: model, parts, rig joints, cut recall, cut precision, ARI, joint error
both ways (% of model height), rig joints that move no geometry, twin pairs
of parts whose joints do not mirror (``usdrig.rig.symmetry.twin_asymmetry``),
structure problems.

Run: ``python benchmarks/quality_rig.py [--data DIR] [--out DIR] [--json FILE] [--seeds 1,2,3,4]``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from benchdata import default_data_dir

from usdrig.api import Options, rig
from usdrig.rig.build import RigOptions
from usdrig.rig.symmetry import mirror_twins, twin_asymmetry

# The 17 characters of ../shared/data (the targets apply to them); the other
# multi-part models are objects (a tank, a camera, a lamp, a car, an engine).
CHARACTERS = (
    "BrainStem.glb",
    "George.glb",
    "Leela.glb",
    "RobotExpressive.glb",
    "character-male-a.glb",
    "character-female-b.glb",
    "character-male-b.glb",
    "character.glb",
    "Character.glb",
    "Bee.glb",
    "Enemy_Large_Gun.glb",
    "Enemy_Large.glb",
    "Enemy_Flying_Gun.glb",
    "Soldier.glb",
    "Medieval.glb",
    "Knight.glb",
    "Barbarian.glb",
)


def models(data: Path) -> list[tuple[Path, Path, dict]]:
    manifest = json.loads((data / "meshes" / "manifest.json").read_text())
    out = []
    for e in manifest["models"]:
        if e.get("gt") and e["parts"] > 1:
            # BrainStem.usdz's gt describes its UsdSkel bindings, not parts: the
            # .glb twin is measured instead.
            if "parts" in json.loads((data / e["gt"]).read_text()):
                out.append((data / e["file"], data / e["gt"], e))
    return out


def run_rigeval(rigeval: Path, stage: Path, gt: Path, motion: Path | None = None) -> dict:
    """rigeval's JSON report on *stage* against *gt* (and *motion*), from a separate process."""
    extra = ["--motion", str(motion)] if motion is not None else []
    proc = subprocess.run(
        [sys.executable, str(rigeval), str(stage), "--gt", str(gt), "--json", *extra],
        capture_output=True,
        text=True,
        check=False,
    )
    if proc.returncode not in (0, 1) or not proc.stdout.strip():
        raise RuntimeError(f"rigeval failed on {stage}: {proc.stderr.strip()[-2000:]}")
    return json.loads(proc.stdout)


def measure(
    model: Path, gt: Path, out_dir: Path, rigeval: Path, components: str, seed: int = 0
) -> dict:
    out = out_dir / (model.stem + ".usdc")
    opts = Options(components=components, rig=RigOptions(seed=seed))
    res = rig(model, output=out, options=opts)
    rep = run_rigeval(rigeval, out, gt)
    counts, g = rep.get("counts", {}), rep.get("gt", {})
    # rigeval averages over every artist joint, IK pole targets and finger
    # joints inside one rigid part included; a rigid rig is better judged by the
    # artist joints that move some part.
    gtd = json.loads(gt.read_text())
    moving = {p["dominant_node"] for p in gtd["parts"]}
    pos = np.array([j["bind_pos"] for j in gtd["joints"] if j["node"] in moving])
    lo, hi = res.rig.model.scene.bbox
    height = float(hi[1] - lo[1]) or 1.0
    near = np.linalg.norm(pos[:, None] - res.rig.joint_positions[None], axis=2).min(axis=1)
    samples = res.details.samples
    twins = mirror_twins(samples.centroid, samples.area, float(np.linalg.norm(hi - lo)))
    pairs, differ = twin_asymmetry(res.rig.component_joint, twins)
    return {
        "model": model.name,
        "components": components,
        "parts": counts.get("parts"),
        "rig_joints": res.rig.n_joints,
        "gt_joints": g.get("gt_joints"),
        "cut_recall": g.get("cut_recall"),
        "cut_precision": g.get("cut_precision"),
        "ari": g.get("ari"),
        "joint_err_gt_to_rig_pct": g.get("joint_err_gt_to_rig_pct"),
        "joint_err_rig_to_gt_pct": g.get("joint_err_rig_to_gt_pct"),
        "moving_artist_joints": int(pos.shape[0]),
        "joint_err_moving_pct": round(100 * float(near.mean()) / height, 2),
        "idle_joints": counts.get("skeleton_joints", 0) - counts.get("joints_moving_parts", 0),
        "twin_pairs": pairs,
        "twin_pairs_differing": differ,
        "structure": rep.get("structure", []),
        "character": model.name in CHARACTERS,
    }


def _meets(r: dict) -> bool:
    """The motion issue's targets for usdrig rig: recall, ARI and the moving joints' error."""
    recall, ari = r["cut_recall"] or 0, r["ari"] or 0
    return recall >= 0.9 and ari >= 0.4 and r["joint_err_moving_pct"] < 5


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = str(default_data_dir())
    ap.add_argument("--data", default=default)
    ap.add_argument("--out", default=None, help="keep the rigged stages in this folder")
    ap.add_argument("--json", default=None, help="also write the rows as JSON")
    ap.add_argument(
        "--seeds",
        default="",
        help="also rig every character with these sampling seeds (e.g. 1,2,3,4) and print "
        "how often it meets the targets: the surface samples' offsets are arbitrary, and "
        "a rule that holds only for some of them is on a knife's edge",
    )
    args = ap.parse_args()
    data = Path(args.data)
    rigeval = data.parent / "tools" / "rigeval.py"
    seeds = [int(x) for x in args.seeds.split(",") if x.strip()]
    rows = []
    spread: dict[str, list[dict]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        out_dir = Path(args.out) if args.out else Path(tmp)
        out_dir.mkdir(parents=True, exist_ok=True)
        for model, gt, _entry in models(data):
            rows.append(measure(model, gt, out_dir, rigeval, "islands"))
            print(f"measured {model.name}", file=sys.stderr)
            if seeds and model.name in CHARACTERS:
                spread[model.name] = [rows[-1]] + [
                    measure(model, gt, out_dir, rigeval, "islands", seed) for seed in seeds
                ]
    head = (
        "| model | parts | rig joints | artist joints | cut recall | cut precision | ARI "
        "| joint err artist->rig % | joint err rig->artist % | moving artist joints "
        "| joint err moving->rig % | idle joints | twin pairs not mirrored |"
    )
    print(head)
    print("|" + " --- |" * 13)
    for r in rows:
        star = " *" if r["character"] else ""
        print(
            f"| {r['model']}{star} | {r['parts']} | {r['rig_joints']} | {r['gt_joints']} "
            f"| {r['cut_recall']} | {r['cut_precision']} | {r['ari']} "
            f"| {r['joint_err_gt_to_rig_pct']} | {r['joint_err_rig_to_gt_pct']} "
            f"| {r['moving_artist_joints']} | {r['joint_err_moving_pct']} | {r['idle_joints']} "
            f"| {r['twin_pairs_differing']} / {r['twin_pairs']} |"
        )
    if spread:
        print()
        print(f"Over the sampling seeds 0 (above) and {', '.join(map(str, seeds))}:")
        print()
        print("| character | targets met | cut recall | ARI | joint err moving->rig % |")
        print("| --- | --- | --- | --- | --- |")
        for name, runs in spread.items():
            met = sum(_meets(r) for r in runs)

            def span(key: str, runs: list[dict] = runs) -> str:
                lo, hi = min(r[key] for r in runs), max(r[key] for r in runs)
                return f"{lo}" if lo == hi else f"{lo} to {hi}"

            print(
                f"| {name} | {met} of {len(runs)} | {span('cut_recall')} | {span('ari')} "
                f"| {span('joint_err_moving_pct')} |"
            )
        total = sum(_meets(r) for runs in spread.values() for r in runs)
        n = sum(len(runs) for runs in spread.values())
        print()
        per_seed = total / (1 + len(seeds))
        print(f"targets met in {total} of {n} runs ({per_seed:.1f} characters a seed)")
    bad = [r for r in rows if r["structure"]]
    for r in bad:
        print(f"structure problems in {r['model']}: {r['structure']}", file=sys.stderr)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
