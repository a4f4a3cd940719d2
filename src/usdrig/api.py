"""The pipeline API: one call rigs a model, runs the hooks and writes the stage.

:func:`rig` is what a pipeline hook, a farm job or a DCC script calls; the
command line is not involved. It reads the model (a file, or a ``Usd.Stage``
that is already open), splits it into components, rigs it, runs the
extension hooks (:mod:`usdrig.hooks`), builds the UsdSkel stage, validates it
with every ``pxr.UsdValidation`` validator and, if asked, writes it
atomically. It returns a frozen :class:`Result`.

Example, on the procedural demo robot:

>>> import tempfile
>>> from pathlib import Path
>>> from usdrig import api, demo
>>> tmp = tempfile.TemporaryDirectory()
>>> robot, walk = demo.write_demo_inputs(tmp.name)
>>> result = api.rig(robot, output=Path(tmp.name) / "robot_rig.usda")
>>> result.output.name, result.output.is_file()
('robot_rig.usda', True)
>>> result.rig.n_joints > 1, result.mapping is None, result.warnings
(True, True, ())
>>> prim = result.stage.GetDefaultPrim()
>>> prim.GetTypeName(), prim.HasAPI("UsdrigProvenanceAPI")
('SkelRoot', True)
>>> prim.GetAttribute("usdrig:componentMode").Get()
'islands'
>>> list(result.timings)[:4]
['read', 'components', 'sampling', 'limbs']
>>> tmp.cleanup()

Motion
------
Given a BVH clip, :func:`rig` also maps the rig's joints onto the clip's
(:mod:`usdrig.motion.mapping`), retargets the clip (:mod:`usdrig.motion.retarget`) and binds
it to the Skeleton as a SkelAnimation; ``Result.mapping`` is the mapping.
``mapping=`` reads a mapping file (written with ``mapping_output=``) that
reproduces or overrides the automatic one.

Pictures
--------
:func:`preview` draws a stage (a path or an open ``Usd.Stage``, usdrig's or
any UsdSkel stage) as a contact sheet, one row per view and one column per
frame, and returns the pixels; :func:`preview_model` draws a model's
components with their contact graph (:mod:`usdrig.preview`).

>>> from usdrig import api, demo
>>> tmp = tempfile.TemporaryDirectory()
>>> robot, walk = demo.write_demo_inputs(tmp.name)
>>> out = api.rig(robot, walk, output=Path(tmp.name) / "robot_walk.usda").output
>>> sheet = api.preview(out, Path(tmp.name) / "robot_walk.png", frames=4, size=128)
>>> sheet.pixels.shape, sheet.times, sheet.views
((256, 512, 3), (0.0, 20.0, 39.0, 59.0), ('front', 'side'))
>>> tmp.cleanup()
"""

from __future__ import annotations

import json
import os
import re
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from types import MappingProxyType

from pxr import Usd

from usdrig import hooks as _hooks
from usdrig.batch.tasks import Row as BatchRow
from usdrig.batch.tasks import Task as BatchTask
from usdrig.checks.validate import Finding, validate_file, validate_stage
from usdrig.core.files import write_text_atomic
from usdrig.core.paths import refuse_output_over_inputs
from usdrig.errors import InputError, OutputError, OutputPathError, UsdrigError
from usdrig.io import ReadOptions, load_motion, load_scene
from usdrig.io.usd import USD_EXTENSIONS, read_usd
from usdrig.io.usd_open import trapped_diagnostics
from usdrig.motion.animate import Animated, animate
from usdrig.motion.animation import with_still_joint
from usdrig.motion.mapping import JointMapping
from usdrig.motion.mapping_file import mapping_to_json
from usdrig.motion.retarget import JOINT_LIMIT_MODES, ROOT_MOTION_MODES
from usdrig.motion.trees import FACINGS
from usdrig.preview import PreviewResult, preview_model
from usdrig.preview import preview_stage as preview
from usdrig.rig.build import RigOptions, RigResult, rig_model
from usdrig.rig.components import MODES, split
from usdrig.rig.ground import attach as attach_ground
from usdrig.rig.ground import find_ground, without
from usdrig.rig.limbs import describe_limbs
from usdrig.rig.rigged import Rig
from usdrig.rig.sampling import sample_components
from usdrig.usd.rig_stage import rig_to_stage, scene_texture_files
from usdrig.usd.stage import (
    GLTF_EXTENSIONS,
    check_output_path,
    save_stage,
    texture_folder,
)

__all__ = [
    "BatchRow",
    "Options",
    "PreviewResult",
    "ReadOptions",
    "Result",
    "batch",
    "preview",
    "preview_model",
    "rig",
]


@dataclass(frozen=True)
class Options:
    """How :func:`rig` rigs and writes a model."""

    components: str = "islands"  # "islands" or "prims" (see usdrig.rig.components)
    epsilon: float | None = None  # contact distance, fraction of the diagonal; None: default
    root_name: str = ""  # SkelRoot name of a standalone rig; "" derives it from the file
    motion_up_axis: str = "auto"  # the clip's up axis: "auto" (detected), "Y" or "Z"
    root_motion: str = "full"  # "full", "in-place" or "none" (usdrig.motion.retarget)
    # "geometry": a joint turns only as far as its parts do not lift off its
    # parent's (usdrig.rig.attachment); "meeting-points": only as far as the
    # points where they meet stay together; "none": the clip's turns as they are.
    joint_limits: str = "geometry"
    # Which way the model's front faces: "auto" (the format's convention, +Z for
    # glTF, -Y for a Z-up USD stage, unless the model's mirror plane says it
    # faces along its other horizontal axis) or a signed axis ("+X", "-Z", ...).
    facing: str = "auto"
    # A floor the model stands on (a display plate, a pedestal) is left out of
    # the rig and held still (usdrig.rig.ground); False rigs it as a part.
    ground: bool = True
    rig: RigOptions = field(default_factory=RigOptions)  # everything else of the method
    # Where the readers may go (glTF URIs, USD layers) and how big inputs may be.
    read: ReadOptions = field(default_factory=ReadOptions)

    def __post_init__(self) -> None:
        if self.components not in MODES:
            raise ValueError(f"components must be one of {MODES}, got {self.components!r}")
        if self.epsilon is not None and not (self.epsilon > 0):
            raise ValueError(f"epsilon must be positive, got {self.epsilon!r}")
        if self.root_motion not in ROOT_MOTION_MODES:
            raise ValueError(
                f"root_motion must be one of {ROOT_MOTION_MODES}, got {self.root_motion!r}"
            )
        if self.facing not in FACINGS:
            raise ValueError(f"facing must be one of {FACINGS}, got {self.facing!r}")
        if self.joint_limits not in JOINT_LIMIT_MODES:
            raise ValueError(
                f"joint_limits must be one of {JOINT_LIMIT_MODES}, got {self.joint_limits!r}"
            )

    def record(self) -> str:
        """The options as compact JSON with sorted keys (epsilon applied), for provenance.

        Two runs with equal records rig and animate a model the same way;
        ``usdrig batch`` compares an output's record with its own to decide
        whether the output is up to date.
        """
        values = asdict(replace(self, epsilon=None, rig=self.rig_options()))
        del values["epsilon"]  # applied to values["rig"]["epsilon"]
        return json.dumps(values, sort_keys=True, separators=(",", ":"))

    def rig_options(self) -> RigOptions:
        """The :class:`~usdrig.rig.build.RigOptions` to rig with (``epsilon`` applied)."""
        return self.rig if self.epsilon is None else replace(self.rig, epsilon=self.epsilon)


@dataclass(frozen=True)
class Result:
    """What :func:`rig` made."""

    stage: Usd.Stage  # the stage written to ``output``, or to be written
    rig: Rig
    warnings: tuple[str, ...]  # the reader's, the rig's, the layer's and the hooks'
    timings: Mapping[str, float]  # step -> seconds, in the order the steps ran
    output: Path | None  # the written file, None when nothing was written
    details: RigResult  # the rigging stages' products (samples, contact graph, clusters)
    animated: Animated | None = None  # mapping, canonical frames and retargeted clip
    mapping_output: Path | None = None  # the mapping file written, if asked

    @property
    def mapping(self) -> JointMapping | None:
        """The joint mapping onto the motion's skeleton; None when no motion was given."""
        return self.animated.mapping if self.animated is not None else None


def rig(
    model: str | os.PathLike[str] | Usd.Stage,
    motion: str | os.PathLike[str] | None = None,
    *,
    output: str | os.PathLike[str] | None = None,
    options: Options | None = None,
    as_layer: bool = False,
    hooks: bool = True,
    validate: bool = True,
    progress: Callable[[str], None] | None = None,
    mapping: str | os.PathLike[str] | None = None,
    mapping_output: str | os.PathLike[str] | None = None,
) -> Result:
    """Rig *model* and build (and optionally write) its UsdSkel stage.

    Steps, each timed in ``Result.timings``: with a motion ``read_motion``
    (first, so that a bad clip fails before the model's work), ``read``,
    ``components``, the rigging stages (``sampling``, ``limbs``,
    ``contact_graph``, ``clustering``, ``tree``, ``elbows``; a model cut at
    the elbow is rigged twice, its stages' seconds summed), with a motion
    ``mapping`` and ``retarget``, the
    ``usdrig.post_rig`` hooks (``post_rig:<name>``), ``stage``, the
    ``usdrig.pre_write`` hooks (``pre_write:<name>``), ``validate`` and
    ``write``.

    Parameters
    ----------
    model : path-like or Usd.Stage
        A glTF/GLB or USD file, or an open stage (read as it is).
    motion : path-like, optional
        A BVH clip to map and retarget onto the rig; the stage then carries
        the clip as a SkelAnimation (time codes are frames at the clip's rate).
    output : path-like, optional
        Write the stage here, atomically (``.usda``, ``.usdc``, ``.usd`` or
        ``.usdz``), or the same rig as glTF 2.0 (``.glb``, ``.gltf``:
        :mod:`usdrig.usd.to_gltf`); checked before any work. None keeps it in
        memory (``Result.stage`` is the USD stage either way).
    options : Options, optional
        Component mode, contact epsilon, SkelRoot name, the method's settings.
    as_layer : bool
        For a USD model: write only the rig, as a layer over the untouched
        model file (:mod:`usdrig.usd.layer`). The model must be a file (or a
        stage opened from one).
    hooks : bool
        Run the entry-point hooks of :mod:`usdrig.hooks` (default True).
    validate : bool
        Validate the stage before writing and refuse to write it with errors
        (for ``as_layer``, errors the input has on its own do not count).
    progress : callable, optional
        Receives one short message per step.
    mapping : path-like, optional
        A mapping file (JSON, see :mod:`usdrig.motion.mapping`) whose joints override
        the automatic mapping. Needs ``motion``.
    mapping_output : path-like, optional
        Write the mapping used as JSON here (atomically). Needs ``motion``.

    Returns
    -------
    Result

    Raises
    ------
    UsdrigError
        A hook failed; the stage fails validation.
    InputError
        The model or clip cannot be read; the model has fewer than two
        components; ``as_layer`` with a model that is not a USD file or with a
        motion; a bad mapping file.
    OutputError
        A bad output path; writing failed.
    """
    opts = options or Options()
    say = progress or (lambda _msg: None)
    if motion is None and (mapping is not None or mapping_output is not None):
        raise UsdrigError(
            "a mapping file needs a motion to map onto",
            file=mapping if mapping is not None else mapping_output,
            hint="give the BVH clip too",
        )
    if motion is not None and as_layer:
        raise InputError(
            "--as-layer writes the rig alone; retargeting a clip onto it is not supported yet",
            file=motion,
            hint="write the animated rig as a standalone stage",
        )
    target = check_output_path(output, gltf=True) if output is not None else None
    gltf_out = target is not None and target.suffix.lower() in GLTF_EXTENSIONS
    if as_layer and gltf_out:
        raise OutputPathError(
            "a rig layer sublayers its input USD file, which glTF cannot do",
            file=target,
            hint="write the layer as .usda or .usdc, or a standalone rig as .glb / .gltf",
        )
    if as_layer and target is not None and target.suffix.lower() == ".usdz":
        raise OutputPathError(
            "a rig layer sublayers its input by path, which a .usdz package cannot hold",
            file=target,
            hint="write the layer as .usda or .usdc, or a standalone rig as .usdz",
        )
    map_target = _check_mapping_output(mapping_output) if mapping_output is not None else None
    inputs = [_model_file(model), motion, mapping]
    if target is not None:
        refuse_output_over_inputs(target, inputs, outputs=[map_target])
    if map_target is not None:
        refuse_output_over_inputs(map_target, inputs)
    timings: dict[str, float] = {}
    clip = None
    if motion is not None:  # first: a bad clip fails before the model's work
        t0 = time.perf_counter()
        clip = load_motion(motion, opts.read)
        timings["read_motion"] = time.perf_counter() - t0
        say(f"read {os.fspath(motion)}: {clip.skeleton.n_joints} joints, {clip.n_frames} frames")

    # 1. Read and split.
    t0 = time.perf_counter()
    if isinstance(model, Usd.Stage):
        scene = read_usd(model, opts.read)
        model_text = model.GetRootLayer().identifier
        layer_input = model.GetRootLayer().realPath
    else:
        scene = load_scene(model, opts.read)
        model_text = os.fspath(model)
        layer_input = model_text
    timings["read"] = time.perf_counter() - t0
    if as_layer:
        _check_layer_input(scene.format, layer_input, model_text)
    t0 = time.perf_counter()
    components = split(scene, opts.components)
    timings["components"] = time.perf_counter() - t0
    say(
        f"read {model_text}: {scene.triangles.shape[0]} triangles, "
        f"{components.n_components} components ({opts.components})"
    )

    # 2. Rig. A floor the model stands on (usdrig.rig.ground) is left out of
    # the rig and bound, once the rig is made, to a joint that holds it still.
    ground = find_ground(components) if opts.ground else None
    if ground is not None:
        names = components.component_source
        plates = ", ".join(sorted({names[c] for c in ground.components.tolist()}))
        say(f"ground: {plates} is the floor the model stands on; it stays still")
    rig_opts = opts.rig_options()
    details = rig_model(components if ground is None else without(ground), rig_opts)
    timings.update(details.timings)
    rigged = details.rig
    limbs = rigged.info.get("limbs") or []
    if limbs:
        # parts cut in limbs (usdrig.rig.limbs): say which, since the rig then
        # has more components than the file has parts
        source = components.component_source
        said = describe_limbs((source[part], kind) for part, kind, _new in limbs)
        say(f"limbs inside one part, cut out: {said}")
    say(f"rigged: {rigged.n_joints} joints")
    context = _hooks.HookContext(
        model=model_text,
        motion="",
        output=target,
        components=opts.components,
        component_count=components.n_components,
        epsilon=float(rig_opts.epsilon),
        as_layer=as_layer,
        options=opts.record(),
    )
    warnings = [*scene.warnings, *rigged.warnings]
    animated = None
    if clip is not None:
        warnings.extend(clip.warnings)
        animated = animate(
            details,
            clip,
            motion_up_axis=opts.motion_up_axis,
            root_motion=opts.root_motion,
            joint_limits=opts.joint_limits,
            mapping_file=mapping,
            facing=opts.facing,
        )
        timings.update(animated.timings)
        warnings.extend(animated.warnings)
        say(
            f"mapped {animated.mapping.n_mapped} of {rigged.n_joints} joints onto "
            f"{len(animated.motion_joints)} clip joints; retargeted {clip.n_frames} frames"
        )
        # From here on the rig is the one the clip drives (re-rooted for it), so
        # that hooks, the stage and the Result all see the joints that are written.
        rigged = animated.rig
        details = replace(details, rig=rigged)
    animation = animated.retargeted.animation if animated is not None else None
    if ground is not None:
        rigged = attach_ground(rigged, ground)
        if animation is not None:
            # the floor's joint is the last, a child of the root
            root = int(rigged.joint_parents[-1])
            animation = with_still_joint(animation, root, rigged.joint_positions[-1])
        details = replace(
            details,
            rig=rigged,
            samples=sample_components(
                rigged.model,
                budget=rig_opts.sample_budget,
                min_per_component=rig_opts.min_samples,
                seed=rig_opts.seed,
            ),
        )
    if hooks:
        warnings.extend(_hooks.run(_hooks.POST_RIG, details, context, timings))

    # 3. Stage. Its textures are referred to in OUT_textures/ beside OUT ("textures/"
    # without an output: usdrig.usd.rig_stage.scene_texture_files gives their bytes).
    folder = texture_folder(target) if target is not None else "textures"
    t0 = time.perf_counter()
    if as_layer:
        from usdrig.usd.layer import rig_layer

        built = rig_layer(details, layer_input, anchor=target)
        stage = built.stage
        warnings.extend(built.warnings)
    else:
        stage = rig_to_stage(
            rigged,
            root_name=opts.root_name,
            animation=animation,
            source_motion=motion,
            texture_folder=folder,
        )
    timings["stage"] = time.perf_counter() - t0
    if hooks:
        warnings.extend(_hooks.run(_hooks.PRE_WRITE, stage, context, timings))

    # 4. Validate, write.
    if validate:
        t0 = time.perf_counter()
        if not as_layer and (scene.look is not None or scene.usd_look is not None):
            # USD warns on stderr about every texture it cannot resolve yet;
            # those the write puts in place are dropped, others are warnings.
            trapped: list[str] = []
            with trapped_diagnostics(trapped):
                findings = new_findings(stage, None)
            warnings.extend(w for w in trapped if f"{folder}/image" not in w)
            findings = _without_textures_to_write(findings, folder)
            if scene.usd_look is not None:
                findings = _unknown_shaders_as_warnings(findings, stage)
        else:
            findings = new_findings(stage, layer_input if as_layer else None)
        timings["validate"] = time.perf_counter() - t0
        _refuse_errors(findings, target)
        warnings.extend(f"USD validation: {f.one_line()}" for f in findings)
    if target is not None:
        t0 = time.perf_counter()
        if gltf_out:
            # The glTF is laid out from the stage just validated, so both agree.
            from usdrig.usd.to_gltf import save_gltf

            warnings.extend(save_gltf(stage, target, scene.look if not as_layer else None)[1])
        else:
            save_stage(stage, target, None if as_layer else scene_texture_files(scene, folder))
        timings["write"] = time.perf_counter() - t0
        say(f"wrote {target}")
    if map_target is not None and animated is not None:
        names = animated.rig.joint_names
        rt = animated.retargeted
        limited = tuple(names[j] for j in rt.held_back.tolist())
        held = {
            names[j]: (float(rt.held_degrees[j]), float((rt.kept[:, j] < 0.99).mean()))
            for j in rt.held_back.tolist()
        }
        text = mapping_to_json(
            animated.mapping,
            model=model_text,
            motion=os.fspath(motion),
            limited=limited,
            held=held,
            modes=dict(zip(names, animated.limit_modes, strict=True)),
        )
        write_text_atomic(map_target, text)
        say(f"wrote {map_target}")
    return Result(
        stage=stage,
        rig=rigged,
        warnings=tuple(warnings),
        timings=MappingProxyType(timings),
        output=target,
        details=details,
        animated=animated,
        mapping_output=map_target,
    )


def _model_file(model: str | os.PathLike[str] | Usd.Stage) -> str | os.PathLike[str] | None:
    """The model's file: the path given, or an open stage's root layer file (None in memory)."""
    if isinstance(model, Usd.Stage):
        return model.GetRootLayer().realPath or None
    return model


def _check_mapping_output(path: str | os.PathLike[str]) -> Path:
    p = Path(path)
    if p.suffix.lower() != ".json":
        raise OutputPathError("a mapping file is JSON: give it a .json name", file=p)
    if not (p.parent if str(p.parent) else Path(".")).is_dir():
        raise OutputPathError("folder does not exist", file=p, hint="create it first")
    return p


def _check_layer_input(fmt: str, path: str, model_text: str) -> None:
    if f".{fmt}" not in USD_EXTENSIONS:
        raise InputError(
            f"a rig layer goes over a USD file, and this model is {fmt}",
            file=model_text,
            hint="write a standalone rig (without as_layer / --as-layer)",
        )
    if not path:
        raise InputError(
            "a rig layer sublayers the model's file, and this stage has no file "
            "(its root layer is in memory)",
            file=model_text,
            hint="save the stage first, or write a standalone rig",
        )


def new_findings(stage: Usd.Stage, layer_input: str | os.PathLike[str] | None) -> list[Finding]:
    """Validation findings of *stage*, less those its sublayered input has on its own."""
    findings = validate_stage(stage)
    if layer_input is None:
        return findings
    baseline = {_finding_key(f) for f in validate_file(layer_input)}
    return [f for f in findings if _finding_key(f) not in baseline]


def _without_textures_to_write(findings: list[Finding], folder: str) -> list[Finding]:
    """The findings less the unresolved textures that the write itself puts in place.

    The stage is validated in memory, before its textures are written next to
    it (or into the package), so its texture paths cannot resolve yet: the
    validators that resolve them (``MissingReferenceValidator``,
    ``NormalMapTextureValidator``) report them. The written file is validated
    with its textures in the tests (``tests/usd/test_look.py``).
    """
    return [
        f
        for f in findings
        if not (
            ("UnresolvableDependency" in f.rule or "InvalidFile" in f.rule)
            and f"{folder}/image" in f.message
        )
    ]


def _unknown_shaders_as_warnings(findings: list[Finding], stage: Usd.Stage) -> list[Finding]:
    """The findings with unknown shader ids of the copied input Materials made warnings.

    A USD input's networks are copied whole, renderer or studio shaders
    included; the local Sdr registry not knowing a shader id (its plugin is
    not installed here) says nothing about the rig, and the input has the same
    finding.
    """
    looks = f"{stage.GetDefaultPrim().GetPath()}/Looks/"
    return [
        replace(f, severity="warning")
        if "MissingShaderIdInRegistry" in f.rule
        and (f.path.startswith(looks) or f"<{looks}" in f.message)
        else f
        for f in findings
    ]


_ABS_PATH = re.compile(r"/[^\s'\"@<>]+")


def _finding_key(f: Finding) -> tuple[str, str, str, str]:
    """A finding with the file paths in its message resolved, so that the input
    seen through the rig layer's relative sublayer (perhaps via a symlinked
    folder) compares equal to the input opened on its own."""
    msg = _ABS_PATH.sub(lambda m: os.path.realpath(m.group(0)), f.message)
    return (f.severity, f.rule, f.path, msg)


def _refuse_errors(findings: list[Finding], target: Path | None) -> None:
    errs = [f for f in findings if f.severity == "error"]
    if errs:
        raise OutputError(
            f"the stage fails USD validation with {len(errs)} errors (first: {errs[0].one_line()})",
            file=target,
            hint="nothing was written; if a usdrig.pre_write hook edits the stage, try "
            "hooks=False, otherwise report it",
        )


def batch(
    models: Iterable[str | os.PathLike[str]],
    motions: Iterable[str | os.PathLike[str]] = (),
    out_dir: str | os.PathLike[str] = "usdrig-batch",
    *,
    model_list: str | os.PathLike[str] | None = None,
    options: Options | None = None,
    jobs: int | None = None,
    scheduler: object = None,
    timeout: float | None = None,
    force: bool = False,
    fmt: str = "usdc",
    progress: Callable[[BatchRow, int, int], None] | None = None,
    started: Callable[[int, int, str], None] | None = None,
) -> tuple[BatchRow, ...]:
    """Rig every model (times every clip, each as the main job does) into *out_dir*.

    Each task runs :func:`rig` in a worker process of its own; outputs are
    ``OUT_DIR/MODEL__CLIP.usdc`` (``MODEL.usdc`` without motions), written
    atomically, with ``report.csv`` and ``report.json`` beside them. A task
    whose output is newer than its inputs and records the same options and
    usdrig version in its provenance is skipped (``force`` runs it again).
    See ``docs/batch.md``.

    Parameters
    ----------
    models, motions : paths or glob patterns
        Models (glTF/GLB/USD) and BVH clips; ``**`` patterns recurse.
    out_dir : path-like
        The output folder (created if needed).
    model_list : path-like, optional
        A file of more model paths or patterns, one a line (``#`` comments);
        relative lines are relative to its folder.
    options : Options, optional
        How every model is rigged and animated.
    jobs : int, optional
        Local worker processes (default: every core). Not with ``scheduler``.
    scheduler : str, distributed.Client or cluster, optional
        Run on a Dask distributed cluster (``pip install 'usdrig[cluster]'``)
        instead: ``"tcp://HOST:PORT"``, a client, or e.g. a ``LocalCluster``.
    timeout : float, optional
        Seconds a task may take; a task past it is killed and its row says
        ``timed out``. None: no limit.
    force : bool
        Run every task, up to date or not.
    fmt : str
        ``"usdc"`` (default) or ``"usda"``.
    progress : callable, optional
        ``progress(row, done, total)`` after every task.
    started : callable, optional
        ``started(to_run, total, where)`` once it is known what will run.

    Returns
    -------
    tuple of BatchRow
        One row per task in the batch's order: ``status`` is ``ok``,
        ``skipped`` (up to date), ``refused`` (bad input), ``failed`` or
        ``timed out``, with ``error``, the counts, ``warnings``, ``seconds``
        and ``peak_memory_mb``.

    Raises
    ------
    InputError
        Bad arguments: no models, a missing input or a pattern that matches
        nothing, ``jobs`` or ``timeout`` not positive, ``jobs`` with
        ``scheduler``, an unreachable scheduler, an output that would be an
        input. Nothing runs then.
    """
    from usdrig.batch.engine import run_batch
    from usdrig.batch.tasks import expand_inputs, make_tasks, read_list
    from usdrig.core.version import __version__

    opts = options or Options()
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise InputError(f"jobs must be a whole number of at least 1, got {jobs!r}")
    if jobs is not None and scheduler is not None:
        raise InputError(
            "--jobs sets the local pool's size; a Dask cluster has its own workers",
            hint="give one of --jobs and --scheduler",
        )
    if timeout is not None and not (timeout > 0):
        raise InputError(f"timeout must be a positive number of seconds, got {timeout!r}")
    if isinstance(models, (str, os.PathLike)):  # one path or pattern, not its characters
        models = [models]
    if isinstance(motions, (str, os.PathLike)):
        motions = [motions]
    patterns = [*models]
    if model_list is not None:
        patterns.extend(read_list(model_list))
    model_paths = expand_inputs(patterns, "model")
    if not model_paths:
        raise InputError("no models to rig", hint="give model files, patterns or --list FILE")
    clip_paths = expand_inputs(motions, "motion")
    if Path(out_dir).exists() and not Path(out_dir).is_dir():
        raise InputError("the output folder is a file", file=out_dir, hint="give a folder")
    record = opts.record()
    tasks = make_tasks(model_paths, clip_paths, out_dir, fmt=fmt, options=opts, record=record)
    rows = run_batch(
        tasks,
        _batch_task,
        out_dir,
        version=__version__,
        options=record,
        jobs=jobs,
        scheduler=scheduler,
        timeout=timeout,
        force=force,
        progress=progress,
        started=started,
    )
    return tuple(rows)


def _batch_task(task: BatchTask) -> dict:
    """One task of :func:`batch`, in its worker process: the main job, or the rig alone."""
    opts = task.options if isinstance(task.options, Options) else Options()
    res = rig(task.model, task.clip or None, output=task.output, options=opts)
    an = res.animated
    return {
        "components": int(res.rig.info["components"]),
        "joints": int(res.rig.n_joints),
        "mapped": None if res.mapping is None else int(res.mapping.n_mapped),
        "frames": None if an is None else int(an.retargeted.animation.n_frames),
        "warnings": list(res.warnings),
    }
