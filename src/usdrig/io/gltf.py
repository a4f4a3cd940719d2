"""Read glTF 2.0 (``.gltf`` with external or data-URI buffers, and ``.glb``) into a Scene.

The reader is a short pipeline, one method per pass of :class:`_Reader`:

1. load the document (GLB container or JSON text) and check ``asset.version``;
2. check ``extensionsRequired`` against what this reader can honour;
3. walk the default scene's node forest and compose world matrices;
4. decode every triangle primitive of every mesh node (and of every
   ``EXT_mesh_gpu_instancing`` instance) and move it to world space;
5. check texture images (a missing file is a warning, never a failure);
6. assemble the :class:`~usdrig.io.scene.Scene`.

Pass 1 and the decoding of buffers and accessors (component type,
``normalized``, ``byteStride``, sparse substitution) are the document layer's
(:mod:`usdrig.io.gltf_document`, which :class:`_Reader` extends); JSON is read
with the standard library so that every malformed value is reported as a
:class:`~usdrig.errors.GltfError` naming the JSON location, e.g.
``accessors[5]`` or ``meshes[2].primitives[0].attributes.POSITION``.

Prim paths
----------
One prim per use of a primitive by a node of the default scene, so a mesh used
by three nodes gives three prims:

``nodes[3]:Body/primitives[0]``
    node index, ``:`` and the node name (left out with its colon when the
    node has no name), then the primitive's index in the node's mesh.
``nodes[3]:Body/instances[7]/primitives[0]``
    the same for instance 7 of a node with ``EXT_mesh_gpu_instancing``.

The node index makes every path unique; the name makes it readable.

Conventions
-----------
* World transforms are the node hierarchy's matrices (``matrix`` or TRS,
  rotations normalised) applied to POSITION in float64. The mesh node's own
  transform is applied to skinned meshes too, and skins are ignored: this is
  the frame ``trimesh.load(path, force="scene")`` returns.
* A transform with negative determinant mirrors the mesh; two indices of each
  of its triangles are swapped so that triangles stay outward facing.
* Triangle strips and fans are expanded as the glTF specification defines.
  Strip triangles that repeat an index are dropped (with a warning): they are
  how exporters join strips, have no area, and would glue separate strips into
  one component. Degenerate triangles of TRIANGLES primitives are kept.
* Points and lines primitives, and primitives without POSITION, are skipped
  with a warning.
* ``Scene.up_axis`` is ``"Y"`` and ``Scene.meters_per_unit`` is 1.0, as the
  glTF specification fixes them.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from usdrig.io.draco import DracoHeaderError, parse_header
from usdrig.io.gltf_document import _INDEX_TYPES, _MESHOPT, _MESHOPT_HINT, _Document
from usdrig.io.gltf_look import read_look
from usdrig.io.options import DEFAULT_READ, ReadOptions
from usdrig.io.scene import PrimInfo, Scene

__all__ = ["read_gltf"]

_TRIANGLES, _STRIP, _FAN = 4, 5, 6
_MODE_NAMES = {
    0: "POINTS",
    1: "LINES",
    2: "LINE_LOOP",
    3: "LINE_STRIP",
    4: "TRIANGLES",
    5: "TRIANGLE_STRIP",
    6: "TRIANGLE_FAN",
}

_DRACO = "KHR_draco_mesh_compression"
_INSTANCING = "EXT_mesh_gpu_instancing"
_DRACO_HINT = "install the decoder with pip install 'usdrig[draco]'"
# Extensions that this reader implements, or that change only appearance,
# lights or metadata and so nothing in a Scene. Any other required extension is
# refused rather than guessed at.
_HONOURED_EXTENSIONS = frozenset(
    {
        _DRACO,
        _INSTANCING,
        "KHR_mesh_quantization",
        "KHR_texture_transform",
        "KHR_texture_basisu",
        "EXT_texture_webp",
        "EXT_texture_avif",
        "MSFT_texture_dds",
        "KHR_lights_punctual",
        "EXT_lights_image_based",
        "KHR_xmp_json_ld",
        "KHR_animation_pointer",
    }
)
_HONOURED_PREFIXES = ("KHR_materials_",)


def read_gltf(path: str | os.PathLike[str], read: ReadOptions = DEFAULT_READ) -> Scene:
    """Read a glTF 2.0 file into a world-space triangle soup.

    Parameters
    ----------
    path : str or path-like
        A ``.gltf`` (JSON, with external or data-URI buffers) or ``.glb`` file.
        The container is recognised by its first bytes, not by its suffix.
    read : ReadOptions
        Where buffer and image URIs may lead (the model's folder and
        ``allow_paths``) and the size limits (:mod:`usdrig.io.options`).

    Returns
    -------
    Scene
        ``points`` (P, 3) float64 world positions, ``triangles`` (T, 3) int64,
        ``tri_prim`` (T,) int64 into ``prims`` (one prim per node use of a
        primitive, see the module docstring for the path format),
        ``up_axis="Y"``, ``meters_per_unit=1.0``, ``format`` ``"gltf"`` or
        ``"glb"``, ``warnings`` and ``info`` with the keys ``nodes``,
        ``meshes``, ``primitives``, ``mesh_nodes``, ``skins``, ``joints``,
        ``animations``, ``materials``, ``images`` and ``generator``.

    Raises
    ------
    GltfError
        On a missing or malformed file, or an unsupported required extension;
        the message is one line naming the file and the JSON location.
    """
    return _Reader(Path(path), read).read()


def _quat_matrix(q: np.ndarray) -> np.ndarray:
    """(3, 3) rotation of a unit quaternion given as (x, y, z, w)."""
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _quat_matrices(q: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations of (N, 4) unit quaternions given as (x, y, z, w)."""
    x, y, z, w = q.T
    r = np.empty((q.shape[0], 3, 3))
    r[:, 0, 0] = 1 - 2 * (y * y + z * z)
    r[:, 0, 1] = 2 * (x * y - z * w)
    r[:, 0, 2] = 2 * (x * z + y * w)
    r[:, 1, 0] = 2 * (x * y + z * w)
    r[:, 1, 1] = 1 - 2 * (x * x + z * z)
    r[:, 1, 2] = 2 * (y * z - x * w)
    r[:, 2, 0] = 2 * (x * z - y * w)
    r[:, 2, 1] = 2 * (y * z + x * w)
    r[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return r


class _Reader(_Document):
    """One read: the default scene's nodes, their primitives and materials, as a Scene."""

    # -- pass 2: extensions ----------------------------------------------------------

    def check_extensions(self) -> None:
        required = self.field(self.doc, "extensionsRequired", "extensionsRequired", list, [])
        for i, name in enumerate(required):
            where = f"extensionsRequired[{i}]"
            if not isinstance(name, str):
                raise self.error("extension names must be strings", where)
            if name in _MESHOPT:
                raise self.error(
                    f"{name} is not supported (meshopt-compressed buffers)",
                    where,
                    hint=_MESHOPT_HINT,
                )
            if name == _DRACO and not _have_draco():
                raise self.error(
                    f"{name}: the file is Draco-compressed and DracoPy is not installed",
                    where,
                    hint=_DRACO_HINT,
                )
            if name not in _HONOURED_EXTENSIONS and not name.startswith(_HONOURED_PREFIXES):
                raise self.error(
                    f"the file requires extension {name}, which usdrig cannot read",
                    where,
                    hint="re-export the file without it",
                )

    def positions(self, prim: dict, where: str) -> tuple[np.ndarray, int] | None:
        """(N, 3) float64 POSITION of a primitive and its accessor index, or None."""
        attrs = self.field(prim, "attributes", where, dict)
        if "POSITION" not in attrs:
            return None
        aw = f"{where}.attributes"
        a = self.index(attrs, "POSITION", aw, "accessors")
        values = self.accessor(a)
        if values.shape[1] != 3:
            raise self.error(f"POSITION accessor is not VEC3 (accessors[{a}])", f"{aw}.POSITION")
        points = values.astype(np.float64)
        if a not in self._finite_checked:
            bad = ~np.isfinite(points).all(axis=1)
            if bad.any():
                raise self.error(
                    f"POSITION holds NaN or infinite values at {int(bad.sum())} of "
                    f"{bad.shape[0]} vertices (first: vertex {int(np.argmax(bad))})",
                    f"accessors[{a}]",
                    hint="fix or remove the broken vertices in the authoring tool",
                )
            self._finite_checked.add(a)
        return points, a

    # -- pass 3: scene graph ---------------------------------------------------------

    def scene_nodes(self) -> list[tuple[int, np.ndarray]]:
        """(node index, (4, 4) world matrix) of every node of the default scene, pre-order."""
        nodes = self.table("nodes")
        scenes = self.table("scenes")
        children: list[list[int]] = []
        parent = np.full(len(nodes), -1, dtype=np.int64)
        for i, node in enumerate(nodes):
            where = f"nodes[{i}]"
            kids = self.field(node, "children", where, list, [])
            for k in range(len(kids)):
                c = self.index_value(kids[k], f"{where}.children[{k}]", "nodes")
                if parent[c] >= 0:
                    raise self.error(
                        f"nodes[{c}] is a child of both nodes[{parent[c]}] and nodes[{i}]",
                        f"{where}.children[{k}]",
                        hint="the node hierarchy must be a forest",
                    )
                parent[c] = i
            children.append(kids)
        if "scene" in self.doc:
            s = self.index(self.doc, "scene", "scene", "scenes")
            roots = self.field(scenes[s], "nodes", f"scenes[{s}]", list, [])
            owner = f"scenes[{s}].nodes"
        elif scenes:
            roots = self.field(scenes[0], "nodes", "scenes[0]", list, [])
            owner = "scenes[0].nodes"
        else:
            roots = np.flatnonzero(parent < 0).tolist()
            owner = "nodes"
        for k in range(len(roots)):
            self.index_value(roots[k], f"{owner}[{k}]", "nodes")

        out: list[tuple[int, np.ndarray]] = []
        seen = np.zeros(len(nodes), dtype=bool)
        stack = [(r, np.eye(4)) for r in reversed(roots)]
        # Each node is visited at most once (a second visit is an error), so the
        # loop ends even on a cyclic hierarchy.
        while stack:
            i, parent_world = stack.pop()
            if seen[i]:
                raise self.error(
                    f"nodes[{i}] is reached twice from {owner} (cycle or shared child)",
                    f"nodes[{i}]",
                    hint="the node hierarchy must be a forest",
                )
            seen[i] = True
            world = parent_world @ self.local_matrix(i)
            out.append((i, world))
            stack.extend((c, world) for c in reversed(children[i]))
        return out

    def local_matrix(self, i: int) -> np.ndarray:
        where = f"nodes[{i}]"
        node = self.table("nodes")[i]
        if "matrix" in node:
            # Column-major in the file.
            return self.numbers(node, "matrix", where, 16, None).reshape(4, 4).T
        m = np.eye(4)
        t = self.numbers(node, "translation", where, 3, (0.0, 0.0, 0.0))
        q = self.numbers(node, "rotation", where, 4, (0.0, 0.0, 0.0, 1.0))
        s = self.numbers(node, "scale", where, 3, (1.0, 1.0, 1.0))
        norm = np.linalg.norm(q)
        if norm < 1e-12:
            raise self.error("rotation is a zero quaternion", where)
        # Exporters write unit quaternions to float precision; normalising
        # removes the resulting shear, as trimesh does.
        m[:3, :3] = _quat_matrix(q / norm) * s
        m[:3, 3] = t
        return m

    def instance_matrices(self, i: int) -> np.ndarray | None:
        """(N, 4, 4) EXT_mesh_gpu_instancing transforms of node i, or None."""
        where = f"nodes[{i}].extensions.{_INSTANCING}"
        ext = self.extensions(self.table("nodes")[i], f"nodes[{i}]").get(_INSTANCING)
        if ext is None:
            return None
        if not isinstance(ext, dict):
            raise self.error("is not a JSON object", where)
        attrs = self.field(ext, "attributes", where, dict)
        found: dict[str, np.ndarray] = {}
        for name, width in (("TRANSLATION", 3), ("ROTATION", 4), ("SCALE", 3)):
            if name in attrs:
                a = self.index(attrs, name, f"{where}.attributes", "accessors")
                values = self.accessor(a).astype(np.float64)
                if values.shape[1] != width or not np.isfinite(values).all():
                    raise self.error(
                        f"{name} must be finite VEC{width} (accessors[{a}])",
                        f"{where}.attributes.{name}",
                    )
                found[name] = values
        counts = {v.shape[0] for v in found.values()}
        if len(counts) != 1:
            raise self.error("attributes are missing or disagree in count", where)
        n = counts.pop()
        # An instance draws at least one triangle: cap the count before its matrices.
        self.read_options.over("instances", n, "max_triangles", file=self.file, where=where)
        m = np.zeros((n, 4, 4))
        m[:, 3, 3] = 1.0
        q = found.get("ROTATION", np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)))
        norm = np.linalg.norm(q, axis=1, keepdims=True)
        if (norm < 1e-12).any():
            raise self.error("ROTATION holds a zero quaternion", f"{where}.attributes.ROTATION")
        s = found.get("SCALE", np.ones((n, 3)))
        m[:, :3, :3] = _quat_matrices(q / norm) * s[:, None, :]
        m[:, :3, 3] = found.get("TRANSLATION", np.zeros((n, 3)))
        return m

    # -- pass 4: primitives ----------------------------------------------------------

    def geometry(self, m: int, k: int) -> tuple[np.ndarray, np.ndarray] | None:
        """Local (N, 3) float64 points and (T, 3) int64 triangles of meshes[m].primitives[k].

        Cached, so that a mesh used by many nodes is decoded once; None (after a
        warning) for primitives that hold no triangles.
        """
        if (m, k) in self._geometry:
            return self._geometry[(m, k)]
        where = f"meshes[{m}].primitives[{k}]"
        prim = self.field(self.table("meshes")[m], "primitives", f"meshes[{m}]", list)[k]
        result = None
        mode = self.field(prim, "mode", where, int, _TRIANGLES)
        if mode not in _MODE_NAMES:
            raise self.error(f"unknown primitive mode {mode}", where)
        if mode not in (_TRIANGLES, _STRIP, _FAN):
            self.warnings.append(f"{where}: {_MODE_NAMES[mode]} primitive skipped (no triangles)")
        elif _DRACO in self.extensions(prim, where) and not self.has_fallback(prim, where):
            result = self.draco_geometry(prim, where)
        else:
            result = self.accessor_geometry(prim, mode, where)
        self._geometry[(m, k)] = result
        return result

    def has_fallback(self, prim: dict, where: str) -> bool:
        """Whether a Draco primitive is to be read from its uncompressed fallback.

        Only when DracoPy is missing and POSITION has data of its own: a
        compressed file's accessors have no bufferView and would read as zeros.
        """
        if _have_draco():
            return False
        attrs = self.field(prim, "attributes", where, dict)
        if "POSITION" not in attrs:
            return False
        a = self.index(attrs, "POSITION", f"{where}.attributes", "accessors")
        if "bufferView" not in self.table("accessors")[a]:
            return False
        self.warnings.append(f"{where}: DracoPy not installed, uncompressed fallback read")
        return True

    def accessor_geometry(
        self, prim: dict, mode: int, where: str
    ) -> tuple[np.ndarray, np.ndarray] | None:
        found = self.positions(prim, where)
        if found is None:
            self.warnings.append(f"{where}: primitive without POSITION skipped")
            return None
        points, pos_acc = found
        n = points.shape[0]
        if "indices" in prim:
            a = self.index(prim, "indices", where, "accessors")
            values = self.accessor(a)
            ctype = self.table("accessors")[a]["componentType"]
            if values.shape[1] != 1 or ctype not in _INDEX_TYPES:
                raise self.error(
                    f"indices accessor must be SCALAR unsigned integers (accessors[{a}])",
                    f"{where}.indices",
                )
            idx = values[:, 0].astype(np.int64)
            if idx.size and idx.max() >= n:
                raise self.error(
                    f"index {idx.max()} (at position {int(np.argmax(idx >= n))}) is out of range "
                    f"of POSITION count {n} (accessors[{a}] vs accessors[{pos_acc}])",
                    f"{where}.indices",
                )
        else:
            idx = np.arange(n, dtype=np.int64)
        return points, self.expand(idx, mode, where)

    def expand(self, idx: np.ndarray, mode: int, where: str) -> np.ndarray:
        """(T, 3) triangles from an index list in TRIANGLES, strip or fan order."""
        n = idx.shape[0]
        if mode == _TRIANGLES:
            if n % 3:
                self.warnings.append(
                    f"{where}: {n} indices is not a multiple of 3, last {n % 3} ignored"
                )
            return idx[: n - n % 3].reshape(-1, 3)
        if n < 3:
            self.warnings.append(f"{where}: {_MODE_NAMES[mode]} with {n} vertices has no triangle")
            return np.zeros((0, 3), dtype=np.int64)
        i = np.arange(n - 2)
        if mode == _FAN:
            # Section 3.7.2.1: p_i = (v_{i+1}, v_{i+2}, v_0).
            return np.stack([idx[i + 1], idx[i + 2], np.full_like(i, idx[0])], axis=1)
        # Section 3.7.2.1: p_i = (v_i, v_{i+(1+i%2)}, v_{i+(2-i%2)}) keeps the winding.
        tris = np.stack([idx[i], idx[i + 1 + i % 2], idx[i + 2 - i % 2]], axis=1)
        joins = (tris[:, 0] == tris[:, 1]) | (tris[:, 1] == tris[:, 2]) | (tris[:, 0] == tris[:, 2])
        if joins.any():
            self.warnings.append(
                f"{where}: {int(joins.sum())} strip triangles with a repeated index "
                "(strip joins) dropped"
            )
        return tris[~joins]

    def draco_geometry(self, prim: dict, where: str) -> tuple[np.ndarray, np.ndarray]:
        ew = f"{where}.extensions.{_DRACO}"
        if not _have_draco():
            raise self.error("the primitive is Draco-compressed", ew, hint=_DRACO_HINT)
        import DracoPy

        ext = self.field(self.extensions(prim, where), _DRACO, f"{where}.extensions", dict)
        # buffer_view checks the view's range against the buffer's bytes.
        data, _ = self.buffer_view(self.index(ext, "bufferView", ew, "bufferViews"))
        self.draco_counts_checked(bytes(data), prim, where, ew)
        try:
            mesh = DracoPy.decode(bytes(data))
            points = np.asarray(mesh.points, dtype=np.float64).reshape(-1, 3)
            faces = np.asarray(mesh.faces, dtype=np.int64).reshape(-1, 3)
        except Exception as e:  # DracoPy raises several types on corrupt data
            raise self.error(f"Draco decoding failed ({type(e).__name__}: {e})", ew) from None
        if not np.isfinite(points).all():
            raise self.error("decoded POSITION holds NaN or infinite values", ew)
        if faces.size and (faces.min() < 0 or faces.max() >= points.shape[0]):
            raise self.error("decoded face index out of range of the decoded points", ew)
        return points, faces

    def draco_counts_checked(self, data: bytes, prim: dict, where: str, ew: str) -> None:
        """Refuse a Draco payload whose header declares more than the limits or accessors allow.

        Read from the header alone (:mod:`usdrig.io.draco`), before the C++
        decoder sizes anything from the counts: faces over ``max_triangles``,
        points over three per allowed triangle (no mesh has more distinct
        corners), faces over what the indices accessor declares (three
        indices each) and points over POSITION's count.
        """
        try:
            head = parse_header(data)
        except DracoHeaderError as e:
            raise self.error(str(e), ew) from None
        opts = self.read_options
        opts.over("Draco faces", head.faces, "max_triangles", file=self.file, where=ew)
        if head.points > 3 * opts.max_triangles:
            raise self.error(
                f"{head.points} Draco points, over the limit of {3 * opts.max_triangles} "
                "(3 x --max-triangles)",
                ew,
                hint="raise it with --max-triangles N (ReadOptions.max_triangles) "
                "if the file is trusted",
            )
        attrs = self.field(prim, "attributes", where, dict)
        # (the accessor's holder, where it is named, its name, what the payload needs, in words)
        wants = [
            (attrs, f"{where}.attributes", "POSITION", head.points, f"{head.points} points"),
            (
                prim,
                where,
                "indices",
                3 * head.faces,
                f"{head.faces} faces need {3 * head.faces} indices",
            ),
        ]
        for holder, source, name, needed, what in wants:
            if name not in holder:
                continue
            a = self.index(holder, name, source, "accessors")
            count = self.field(self.table("accessors")[a], "count", f"accessors[{a}]", int)
            if needed > count:
                raise self.error(
                    f"the {head.method} Draco payload declares {what}, more than "
                    f"accessors[{a}] ({name}) declares ({count})",
                    ew,
                )

    # -- pass 5: images --------------------------------------------------------------

    def check_images(self) -> None:
        for i, image in enumerate(self.table("images")):
            uri = self.field(image, "uri", f"images[{i}]", str, None)
            if uri is None or uri.startswith("data:") or "://" in uri:
                continue
            if not self.local_file(uri, f"images[{i}].uri", "image").is_file():
                self.warnings.append(
                    f"images[{i}]: texture file {uri!r} not found; "
                    "the geometry is read and its material keeps its factors"
                )

    # -- pass 6: assemble ------------------------------------------------------------

    def material(self, prim: dict, where: str) -> tuple[str, np.ndarray]:
        if "material" not in prim:
            return "", np.ones(4)
        i = self.index(prim, "material", where, "materials")
        mat = self.table("materials")[i]
        mw = f"materials[{i}]"
        name = self.field(mat, "name", mw, str, "") or mw
        pbr = self.field(mat, "pbrMetallicRoughness", mw, dict, {})
        color = self.numbers(pbr, "baseColorFactor", f"{mw}.pbrMetallicRoughness", 4, np.ones(4))
        return name, np.clip(color, 0.0, 1.0)

    def info(self, mesh_nodes: int) -> dict:
        meshes = self.table("meshes")
        joints: set[int] = set()
        for i, skin in enumerate(self.table("skins")):
            listed = self.field(skin, "joints", f"skins[{i}]", list)
            joints.update(j for j in listed if type(j) is int)
        asset = self.doc["asset"]
        return {
            "nodes": len(self.table("nodes")),
            "meshes": len(meshes),
            "primitives": sum(
                len(self.field(m, "primitives", f"meshes[{i}]", list)) for i, m in enumerate(meshes)
            ),
            "mesh_nodes": mesh_nodes,
            "skins": len(self.table("skins")),
            "joints": len(joints),
            "animations": len(self.table("animations")),
            "materials": len(self.table("materials")),
            "images": len(self.table("images")),
            "generator": self.field(asset, "generator", "asset", str, ""),
        }

    def read(self) -> Scene:
        self.load_document()
        self.check_extensions()
        nodes = self.scene_nodes()
        meshes = self.table("meshes")

        points: list[np.ndarray] = []
        triangles: list[np.ndarray] = []
        paths: list[str] = []
        materials: list[str] = []
        colors: list[np.ndarray] = []
        groups: list[int] = []
        sources: list[tuple[int, int, int, int, int]] = []
        n_groups = 0
        n_points = 0
        n_tris = 0
        mesh_nodes = 0
        for i, world in nodes:
            node = self.table("nodes")[i]
            nw = f"nodes[{i}]"
            if "mesh" not in node:
                continue
            m = self.index(node, "mesh", nw, "meshes")
            mesh_nodes += 1
            prims = self.field(meshes[m], "primitives", f"meshes[{m}]", list)
            name = self.field(node, "name", nw, str, "")
            label = f"{nw}:{name}" if name else nw
            instances = self.instance_matrices(i)
            uses = [(label, world)]
            if instances is not None:
                uses = [
                    (f"{label}/instances[{j}]", world @ inst) for j, inst in enumerate(instances)
                ]
            for k in range(len(prims)):
                pw = f"meshes[{m}].primitives[{k}]"
                if not isinstance(prims[k], dict):
                    raise self.error("is not a JSON object", pw)
                geom = self.geometry(m, k)
                if geom is None:
                    continue
                local, tris = geom
                # Instancing multiplies triangles without bytes: cap before placing them.
                n_tris += tris.shape[0] * len(uses)
                self.read_options.over(
                    "triangles", n_tris, "max_triangles", file=self.file, where=pw
                )
                mat_name, color = self.material(prims[k], pw)
                mat_index = prims[k]["material"] if "material" in prims[k] else -1
                for u, (use_label, matrix) in enumerate(uses):
                    with np.errstate(over="ignore", invalid="ignore"):
                        world_points = local @ matrix[:3, :3].T + matrix[:3, 3]
                    if not np.isfinite(world_points).all():
                        raise self.error(
                            f"the world transform of {use_label} takes {pw} to infinity", nw
                        )
                    if np.linalg.slogdet(matrix[:3, :3])[0] < 0:
                        # A mirroring transform turns the faces inside out.
                        tris_w = tris[:, [0, 2, 1]]
                    else:
                        tris_w = tris
                    points.append(world_points)
                    triangles.append(tris_w + n_points)
                    sources.append((m, k, mat_index, n_points, world_points.shape[0]))
                    n_points += world_points.shape[0]
                    paths.append(f"{use_label}/primitives[{k}]")
                    materials.append(mat_name)
                    colors.append(color)
                    # One node use moves all its primitives by one transform,
                    # unless a skin deforms them.
                    groups.append(-1 if "skin" in node else n_groups + u)
            n_groups += len(uses)
        self.check_images()
        look = read_look(self, sources, n_points) if self.read_options.look else None
        if not triangles:
            self.warnings.append("the default scene holds no triangles")
        counts = np.array([t.shape[0] for t in triangles], dtype=np.int64)
        return Scene(
            points=np.concatenate(points) if points else np.zeros((0, 3)),
            triangles=(
                np.concatenate(triangles).astype(np.int64, copy=False)
                if triangles
                else np.zeros((0, 3), dtype=np.int64)
            ),
            tri_prim=np.repeat(np.arange(len(paths), dtype=np.int64), counts),
            prims=PrimInfo(
                paths=tuple(paths),
                materials=tuple(materials),
                colors=np.array(colors, dtype=np.float64).reshape(-1, 4),
                groups=np.array(groups, dtype=np.int64),
            ),
            up_axis="Y",
            meters_per_unit=1.0,
            file=self.file,
            format=self.format,
            warnings=tuple(self.warnings),
            info=self.info(mesh_nodes),
            look=look,
        )


def _have_draco() -> bool:
    try:
        import DracoPy  # noqa: F401
    except ImportError:
        return False
    return True
