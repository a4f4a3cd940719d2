"""``usdrig inspect``: what a model file holds, as one JSON-able dict."""

from __future__ import annotations

import os

import numpy as np

from usdrig.core.facing import model_facing
from usdrig.io import load_scene
from usdrig.io.options import DEFAULT_READ, ReadOptions
from usdrig.rig.components import split
from usdrig.rig.ground import find_ground
from usdrig.rig.limbs import describe_limbs, find_limbs
from usdrig.rig.sampling import sample_components
from usdrig.rig.symmetry import mirror_plane_scores


def inspect_model(
    path: str | os.PathLike[str],
    mode: str = "islands",
    *,
    graph: bool = False,
    read: ReadOptions = DEFAULT_READ,
) -> dict:
    """Facts about the model at *path*: format, axes, units, counts, bbox, warnings.

    Keys always present: ``file``, ``format``, ``up_axis``, ``meters_per_unit``,
    ``triangles``, ``points``, ``components``, ``component_mode``, ``prims``,
    ``bbox_min``, ``bbox_max``, ``bbox_size``, ``facing`` (the axis the main job
    takes the model to face and why, :func:`usdrig.core.facing.model_facing`),
    ``warnings``, plus whatever the
    reader reports about meshes, skins and animations already in the file
    (under ``file_contents``). With *graph*, ``graph`` holds the contact graph's
    nodes, contact and proximity edges and pieces before repair. *read*: where the
    reader may go and how big the model may be (:mod:`usdrig.io.options`).
    """
    scene = load_scene(path, read)
    model = split(scene, mode)
    lo, hi = scene.bbox
    counts = np.bincount(model.tri_component, minlength=model.n_components)
    rep = {
        "file": str(path),
        "format": scene.format,
        "up_axis": scene.up_axis,
        "meters_per_unit": scene.meters_per_unit,
        "triangles": int(scene.triangles.shape[0]),
        "points": int(scene.points.shape[0]),
        "component_mode": mode,
        "components": model.n_components,
        "component_triangles": {
            "min": int(counts.min()) if counts.size else 0,
            "median": float(np.median(counts)) if counts.size else 0.0,
            "max": int(counts.max()) if counts.size else 0,
        },
        "prims": len(scene.prims.paths),
        "bbox_min": [round(float(v), 6) for v in lo],
        "bbox_max": [round(float(v), 6) for v in hi],
        "bbox_size": [round(float(v), 6) for v in hi - lo],
        "file_contents": dict(sorted(scene.info.items())),
        "warnings": list(scene.warnings),
    }
    # Which way the main job will take the model to face (usdrig.core.facing.model_facing).
    samples = sample_components(model)
    facing, how = "", ""
    diagonal = float(np.linalg.norm(hi - lo)) or 1.0
    if scene.triangles.shape[0]:
        scores = mirror_plane_scores(samples.centroid, samples.area, diagonal)[2]
        facing, how = model_facing(scene.points, scene.triangles, scene.up_axis, scores)
    rep["facing"] = {"axis": facing, "from": how}
    # The limbs inside one part the rig will cut out, with the default
    # options (usdrig.rig.limbs): the rig then has more components than this.
    rep["limbs"] = []
    if scene.triangles.shape[0] and model.n_components:
        found = find_limbs(model, samples)
        if found is not None:
            sources = model.component_source
            rep["limbs"] = [{"part": sources[c], "limb": kind} for c, kind, _k in found.limbs]
    # The floor the model stands on, which the rig leaves out and holds still
    # (usdrig.rig.ground).
    found_ground = find_ground(model) if model.n_components else None
    sources = model.component_source
    rep["ground"] = (
        []
        if found_ground is None
        else sorted({sources[c] for c in found_ground.components.tolist()})
    )
    if graph:
        from usdrig.rig.contact import contact_graph, graph_report

        g = contact_graph(model, samples)
        rep["graph"] = graph_report(g)
        rep["warnings"].extend(g.warnings)
    return rep


def format_report(rep: dict) -> str:
    """The human-readable form of :func:`inspect_model`'s dict."""
    unit = rep["meters_per_unit"]
    lines = [
        f"{rep['file']}",
        f"  format          {rep['format']}",
        f"  up axis         {rep['up_axis']}",
        f"  metres per unit {unit:g}",
        f"  triangles       {rep['triangles']}",
        f"  components      {rep['components']} ({rep['component_mode']}; "
        f"triangles per component min {rep['component_triangles']['min']}, "
        f"median {rep['component_triangles']['median']:g}, "
        f"max {rep['component_triangles']['max']})",
        f"  prims           {rep['prims']}",
        "  bbox            min " + _vec(rep["bbox_min"]) + "  max " + _vec(rep["bbox_max"]),
        "  size            " + _vec(rep["bbox_size"]),
    ]
    if rep.get("facing", {}).get("axis"):
        lines.append(f"  faces           {rep['facing']['axis']} ({rep['facing']['from']})")
    if rep.get("limbs"):
        said = describe_limbs((x["part"], x["limb"]) for x in rep["limbs"])
        lines.append(f"  limbs to cut    {said}")
    if rep.get("ground"):
        lines.append(
            f"  ground          {', '.join(rep['ground'])} (left out of the rig, held still)"
        )
    width = max([15, *map(len, rep["file_contents"])])
    for k, v in rep["file_contents"].items():
        lines.append(f"  {k:<{width}} {v}")
    if "graph" in rep:
        g = rep["graph"]
        lines.append(
            f"  contact graph   {g['nodes']} nodes, {g['contact_edges']} contact edges, "
            f"{g['proximity_edges']} proximity edges, {g['pieces_before_repair']} pieces before "
            f"repair (epsilon {g['epsilon']['relative']:.2%} of the diagonal, "
            f"{g['samples']} samples)"
        )
    lines.append(f"  warnings        {len(rep['warnings'])}")
    lines.extend(f"    - {w}" for w in rep["warnings"])
    return "\n".join(lines)


def _vec(v: list[float]) -> str:
    return "(" + ", ".join(f"{x:.4g}" for x in v) + ")"
