"""The ``usdrig`` command line.

Subcommands: ``inspect``, ``rig``, ``check``, ``motion``, ``preview``, ``batch``,
``demo``. The bare form ``usdrig IN MOTION OUT`` is the main job (rig a model and
retarget a clip onto it). Errors a user can act on print one line and exit 2 (bad input) or 1; an
unexpected failure prints one line asking for a report (``--debug`` or
``USDRIG_DEBUG=1`` shows the traceback).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from collections.abc import Sequence

from usdrig.core.version import __version__
from usdrig.errors import UsdrigError

SUBCOMMANDS = ("inspect", "rig", "motion", "check", "preview", "batch", "demo")

MAIN_EPILOG = """\
the main job:
  usdrig IN MOTION OUT   rig IN, map its skeleton onto MOTION's, retarget the clip, write OUT
                         ('usdrig IN MOTION OUT --help' for its options)

commands:
  inspect MODEL          what a glTF/GLB/USD model holds (components, bbox, units)
  rig MODEL OUT.usda     build a skeleton over the model's parts, bind them rigidly
  motion IN.bvh OUT.usda convert a BVH clip to a UsdSkel Skeleton + SkelAnimation
  check STAGE...         validate USD stages (OpenUSD's validators and usdrig's UsdSkel rules)
  preview STAGE OUT.png  contact sheet: the stage posed at frames over its time range
  batch MODEL... --out DIR  a library at once: every model times every --motion clip
  demo OUT.usda          the main job on a procedural robot and walk (inputs beside OUT)

examples:
  usdrig demo demo/robot_walk.usda
  usdrig robot.glb walk.bvh robot_walk.usda --mapping-out map.json
  usdrig robot.glb walk.bvh robot_walk.glb    (glTF 2.0: one skin, one animation)
  usdrig inspect robot.glb --json
  usdrig rig robot.glb robot_rig.usda
  usdrig motion walk.bvh walk.usda --meters-per-unit 1
  usdrig check walk.usda robot_rig.usda --strict
  usdrig preview robot_walk.usda robot_walk.png --skeleton
  usdrig batch 'library/**/*.glb' --motion walk.bvh kick.bvh --out rigged/

Run 'usdrig COMMAND --help' for a command's options.
"""


class Console:
    """Progress and warnings on stderr; results on stdout."""

    def __init__(self, quiet: bool = False) -> None:
        self.quiet = quiet
        self._t0 = time.perf_counter()

    def progress(self, msg: str) -> None:
        if not self.quiet:
            dt = time.perf_counter() - self._t0
            print(f"usdrig [{dt:6.2f}s] {msg}", file=sys.stderr, flush=True)

    def warn(self, msg: str) -> None:
        print(f"usdrig: warning: {msg}", file=sys.stderr, flush=True)


def _parser_inspect(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "inspect",
        help="describe a model file",
        description="Describe a glTF/GLB or USD model: format, up axis, units, triangles, "
        "components, bounding box, prims, and skins and animations already in the file.",
        epilog="examples:\n  usdrig inspect BrainStem.glb\n"
        "  usdrig inspect tractor.usda --components prims --json",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("model", help="a .gltf, .glb, .usd, .usda, .usdc or .usdz file")
    _add_components(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--graph",
        action="store_true",
        help="also build the contact graph: nodes, contact and proximity edges, "
        "connected pieces before repair",
    )
    p.add_argument(
        "--preview",
        default=None,
        metavar="OUT.png",
        help="also draw the components in distinct colours with the contact graph over them "
        "(nodes at component centres, contact edges solid, proximity edges dashed)",
    )
    _add_read(p, model=True)


def _add_components(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--components",
        choices=("islands", "prims"),
        default="islands",
        help="islands: connected triangle sets after welding (default); "
        "prims: one per glTF node primitive or USD Mesh prim",
    )


def _add_read(
    p: argparse.ArgumentParser, *, model: bool = False, clip: bool = False, usd: bool = False
) -> None:
    """The options of usdrig.io.options.ReadOptions that the command's inputs need."""
    g = p.add_argument_group(
        "confinement and limits",
        "for files from anyone (see docs/reliability.md); a file over a limit is refused "
        "with exit 2",
    )
    from usdrig.io.options import ReadOptions

    d = ReadOptions()
    if model:
        g.add_argument(
            "--allow-path",
            action="append",
            default=[],
            metavar="DIR",
            help="glTF: also read buffer and image URIs that resolve inside DIR (repeatable); "
            "by default only the model's own folder, never an absolute path",
        )
    if model or usd:
        g.add_argument(
            "--confine",
            action="append",
            default=[],
            metavar="DIR",
            help="USD: every layer the stage composes must resolve inside DIR, checked "
            "before it is read (repeatable); by default USD references are free",
        )
    for field, metavar, what, wanted in _LIMITS:
        if wanted in ("any", "model" if model else "", "clip" if clip else ""):
            default = getattr(d, field)
            real = isinstance(default, float)
            g.add_argument(
                "--" + field.replace("_", "-"),
                type=_positive_float if real else _positive_int,
                default=default,
                metavar=metavar,
                help=f"{what} (default {default:g})" if real else f"{what} (default {default})",
            )


# The size limits of ReadOptions on the command line: (field, metavar, help,
# the inputs they are for: "any", "model" or "clip").
_LIMITS = (
    ("max_file_mb", "MB", "largest input file", "any"),
    ("max_triangles", "N", "most triangles of a model", "model"),
    ("max_joints", "N", "most joints of a clip", "clip"),
    ("max_frames", "N", "most frames of a clip", "clip"),
)


def _read_options(args: argparse.Namespace):
    """The ReadOptions the command line asks for."""
    from usdrig.io.options import ReadOptions

    d = ReadOptions()
    return ReadOptions(
        allow_paths=tuple(getattr(args, "allow_path", ())),
        confine=tuple(getattr(args, "confine", ())),
        **{field: getattr(args, field, getattr(d, field)) for field, *_ in _LIMITS},
    )


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be a positive whole number: {text!r}")
    return v


# usdrig.core.facing.FACINGS, spelled out so that the command line starts without
# numpy (tests/motion/test_facing.py checks they agree).
FACING_CHOICES = ("auto", "+X", "-X", "+Y", "-Y", "+Z", "-Z")


def joined_facing(argv: Sequence[str]) -> list[str]:
    """*argv* with ``--facing -Z`` written ``--facing=-Z``.

    argparse reads a value that starts with a dash as an option of its own
    (``--facing -Z`` failed with "expected one argument"); a signed axis after
    ``--facing`` is its value.
    """
    out: list[str] = []
    it = iter(argv)
    for a in it:
        if a == "--facing":
            nxt = next(it, None)
            if nxt is None:
                out.append(a)
            elif nxt in FACING_CHOICES:
                out.append(f"--facing={nxt}")
            else:
                out.extend((a, nxt))
        else:
            out.append(a)
    return out


def _add_facing(p: argparse.ArgumentParser, help_text: str) -> None:
    p.add_argument("--facing", choices=FACING_CHOICES, default="auto", help=help_text)


def _add_epsilon(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--epsilon",
        type=_positive_float,
        default=None,
        metavar="E",
        help="contact distance as a fraction of the bounding-box diagonal (default 0.005)",
    )


def _add_ground(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--ground",
        choices=("floor", "part"),
        default="floor",
        help="floor: a plate the model stands on (flat, beneath it, under all its feet) "
        "is left out of the rig and held still (default); part: it is rigged as a part",
    )


def _parser_rig(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "rig",
        help="rig a multi-part model (skeleton + rigid binding)",
        description="Rig a model made of separate rigid parts: build the contact graph "
        "between its components, cluster it into a skeleton tree, and bind every component "
        "rigidly to one joint. Writes the model in its rest pose as UsdSkel: a SkelRoot "
        "(the default prim) with a Skeleton and every component's geometry bound to it.",
        epilog="examples:\n  usdrig rig BrainStem.glb brainstem_rig.usda\n"
        "  usdrig rig tractor.usda tractor_rig.usdc --components prims\n"
        "  usdrig rig robot.glb robot_rig.glb",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("model", help="a .gltf, .glb, .usd, .usda, .usdc or .usdz file")
    p.add_argument(
        "out",
        help="output .usda, .usdc, .usd or .usdz (UsdSkel), or .glb or .gltf (glTF 2.0 with "
        "one skin); the extension chooses the format",
    )
    _add_components(p)
    _add_epsilon(p)
    _add_ground(p)
    p.add_argument(
        "--as-layer",
        action="store_true",
        help="USD models only: write only the rig, as a layer whose sublayer is the "
        "untouched input (meshes keep their paths, bound by overs)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress output")
    _add_read(p, model=True)


def _parser_motion(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "motion",
        help="convert a BVH clip to UsdSkel",
        description="Convert a BVH clip to a UsdSkel stage: a SkelRoot (the default prim) "
        "holding a Skeleton and a bound SkelAnimation, one time code per frame at the clip's "
        "rate. The format is chosen by the extension (.usda text, .usdc/.usd binary, "
        ".usdz package).",
        epilog="examples:\n  usdrig motion walk.bvh walk.usda\n"
        "  usdrig motion walk.bvh walk.usdc --meters-per-unit 1      # centimetres to metres\n"
        "  usdrig motion zombie.bvh zombie.usda --motion-up-axis Z --up-axis Y",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("bvh", help="input .bvh clip")
    p.add_argument(
        "out", help="output .usda, .usdc, .usd or .usdz (the extension chooses the format)"
    )
    p.add_argument(
        "--motion-up-axis",
        choices=("Y", "Z", "auto"),
        default="Y",
        help="up axis the clip was recorded in (default Y, the BVH convention; auto: "
        "detected from the skeleton, as the main job does)",
    )
    p.add_argument(
        "--motion-meters-per-unit",
        type=_positive_float,
        default=0.01,
        metavar="M",
        help="size of one clip unit in metres (default 0.01: centimetres)",
    )
    p.add_argument(
        "--up-axis",
        choices=("Y", "Z"),
        default=None,
        help="stage up axis (default: the clip's); the skeleton is rotated to match",
    )
    p.add_argument(
        "--meters-per-unit",
        type=_positive_float,
        default=None,
        metavar="M",
        help="stage metres per unit (default: the clip's); translations are rescaled",
    )
    p.add_argument("--quiet", action="store_true", help="no progress output")
    _add_read(p, clip=True)


def _parser_check(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "check",
        help="validate USD stages (UsdValidation + usdrig's UsdSkel rules)",
        description="Run every registered pxr.UsdValidation validator, usdrig's UsdSkel rules "
        "among them (usdrig.checks:*), and print one finding per line: severity, rule, prim "
        "path, message. Exit 1 if any error (with --strict: any warning), 2 if a file cannot "
        "be read, 0 otherwise. --fix repairs what is safe (normalises joint weights, applies "
        "a missing SkelBindingAPI, authors missing stage metadata with the values readers "
        "already assume, sets defaultPrim to the only root prim), says what it changed, and "
        "checks the repaired file; the input is only written with --in-place.",
        epilog="examples:\n  usdrig check walk.usda\n  usdrig check *.usda --strict --json\n"
        "  usdrig check model.usda --fix                   # writes model.fixed.usda\n"
        "  usdrig check model.usda --fix -o repaired.usdc\n"
        "  usdrig check model.usda --fix --in-place",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("stages", nargs="+", metavar="STAGE", help=".usd, .usda, .usdc or .usdz files")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--strict", action="store_true", help="warnings fail too (exit 1)")
    p.add_argument("--fix", action="store_true", help="repair what is safe, then re-check")
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--in-place", action="store_true", help="with --fix: overwrite the input (atomically)"
    )
    where.add_argument(
        "-o",
        "--output",
        metavar="OUT",
        default=None,
        help="with --fix: write the repaired stage here (default STEM.fixed.EXT beside it)",
    )
    _add_read(p, usd=True)


def _parser_preview(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "preview",
        help="draw a stage posed at frames over its time range (a contact sheet)",
        description="Draw the stage's geometry posed and skinned by UsdSkel at frames spread "
        "over its time range (the rest pose when it has none): one row per view, one column "
        "per frame, each cell labelled with its time code, one scale for every cell, parts "
        "coloured by the joint that moves them, the floor drawn under them. OUT's extension "
        "chooses the format: .png (8-bit) or .exr (half float).",
        epilog="examples:\n  usdrig preview robot_walk.usda robot_walk.png\n"
        "  usdrig preview robot_walk.usda walk.png --frames 4 --views front,side,top --skeleton\n"
        "  usdrig preview robot_walk.usda walk.exr --sequence frames/   # frames/walk.0000.exr ...",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("stage", metavar="STAGE", help="a .usd, .usda, .usdc or .usdz stage")
    p.add_argument("out", metavar="OUT", help="the image: .png or .exr (with --sequence: the name)")
    when = p.add_mutually_exclusive_group()
    when.add_argument(
        "--frames",
        type=int,
        default=None,
        metavar="N",
        help="frames spread over the time range (default 8; with --sequence every frame)",
    )
    when.add_argument(
        "--times", default=None, metavar="T,T,...", help="the time codes to show, in order"
    )
    p.add_argument(
        "--views",
        default="front,side",
        metavar="V,V",
        help="rows, from front, side, top, three-quarter (default front,side)",
    )
    p.add_argument("--size", default="256", metavar="W[xH]", help="pixels per cell (default 256)")
    p.add_argument("--skeleton", action="store_true", help="draw the bones and pivots on top")
    p.add_argument(
        "--color",
        choices=("joints", "parts", "display"),
        default="joints",
        help="joints: by the joint that moves each part (default); parts: one colour per "
        "Mesh prim; display: the prims' displayColor",
    )
    p.add_argument(
        "--sequence",
        default=None,
        metavar="DIR",
        help="write one image per frame into DIR instead (DIR/<OUT stem>.0000<OUT ext>, ...)",
    )
    _add_facing(
        p,
        "the axis of the stage the character faces, for the front view (default auto: "
        "the Skeleton's usdrig:facing, which the main job records, else +Z for a Y-up "
        "stage and -Y for a Z-up one)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress output")
    _add_read(p, usd=True)


def _parser_demo(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="the main job on a procedural robot and walk",
        description="Write the embedded procedural inputs (a 25-part robot robot.glb and a "
        "walk walk.bvh), then run the main job on them: rig the robot, map and retarget the "
        "walk, write OUT. Also writes the walk alone as UsdSkel (walk.usda), the rig in its "
        "rest pose (robot_rig.usda) and the mapping (robot_walk.map.json) beside the inputs.",
        epilog="examples:\n  usdrig demo demo/robot_walk.usda\n"
        "  usdrig demo out.usdc --inputs /tmp/demo-inputs",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "out",
        nargs="?",
        default=None,
        metavar="OUT",
        help="output .usda, .usdc, .usd or .usdz (default DIR/robot_walk.usda)",
    )
    p.add_argument(
        "--inputs",
        default=None,
        metavar="DIR",
        help="folder for robot.glb, walk.bvh and the by-products (default: OUT's folder, "
        "or usdrig-demo without OUT)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress output")


def _parser_batch(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "batch",
        help="a library at once: every model times every clip, in parallel, resumable",
        description="Run the main job for every MODEL times every --motion clip (or "
        "'usdrig rig' for every MODEL without --motion), in parallel: by default on a "
        "local pool of --jobs worker processes, with --scheduler on a Dask distributed "
        "cluster. Outputs go to DIR as MODEL__CLIP.usdc (MODEL.usdc without clips), with "
        "DIR/report.csv and DIR/report.json: one row per task (status ok, skipped, refused, "
        "failed or timed out, the error, counts, warnings, seconds, peak memory). A task "
        "whose output is newer than its inputs and was made with the same options and "
        "usdrig version is skipped (--force runs it). Exit 0 if every task succeeded, 1 if "
        "any did not, 2 for bad arguments.",
        epilog="examples:\n"
        "  usdrig batch 'library/**/*.glb' --motion walk.bvh kick.bvh --out rigged/\n"
        "  usdrig batch --list models.txt --out rigs/ --jobs 8 --timeout 600\n"
        "  usdrig batch 'library/*.glb' --motion walk.bvh --out rigged/ "
        "--scheduler tcp://farm:8786\n"
        "Quote patterns so that usdrig expands them ('**' recurses). A cluster's workers "
        "need usdrig (pip install 'usdrig[cluster]') and the same paths as this machine.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "models",
        nargs="*",
        metavar="MODEL",
        help="model files or glob patterns (.gltf, .glb, .usd, .usda, .usdc, .usdz)",
    )
    p.add_argument(
        "--list",
        dest="model_list",
        default=None,
        metavar="FILE",
        help="a file of more model paths or patterns, one a line (# comments); relative "
        "lines are relative to its folder",
    )
    p.add_argument(
        "--motion",
        nargs="+",
        action="extend",
        default=[],
        metavar="CLIP",
        help="BVH clips (or patterns): every model is animated with each; without it, "
        "the models are rigged alone",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="the output folder")
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--jobs",
        type=_positive_int,
        default=None,
        metavar="N",
        help="local worker processes (default: every core)",
    )
    where.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run on a Dask distributed cluster instead (tcp://HOST:PORT)",
    )
    p.add_argument(
        "--timeout",
        type=_positive_float,
        default=None,
        metavar="SECONDS",
        help="a task running longer is killed and reported as timed out (default: no limit)",
    )
    p.add_argument("--force", action="store_true", help="run every task, even up to date")
    p.add_argument(
        "--format",
        choices=("usdc", "usda"),
        default="usdc",
        help="output format (default usdc, binary)",
    )
    _add_components(p)
    _add_epsilon(p)
    _add_ground(p)
    _add_motion_options(p)
    p.add_argument(
        "--quiet", action="store_true", help="no progress output (the report is still written)"
    )
    _add_read(p, model=True, clip=True)


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1: {text!r}")
    return v


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (v > 0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a positive number: {text!r}")
    return v


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="usdrig",
        usage="usdrig [-h] [--version] COMMAND ...\n       usdrig IN MOTION OUT",
        description="Automatic rigging and animation of multi-part 3D models, written as UsdSkel.",
        epilog=MAIN_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"usdrig {__version__}")
    parser.add_argument(
        "--debug", action="store_true", help="show a traceback on unexpected errors"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", prog="usdrig")
    _parser_inspect(sub)
    _parser_rig(sub)
    _parser_motion(sub)
    _parser_check(sub)
    _parser_preview(sub)
    _parser_batch(sub)
    _parser_demo(sub)
    return parser


def cmd_inspect(args: argparse.Namespace) -> int:
    from usdrig.rig.report import format_report, inspect_model

    if args.preview is not None:
        from usdrig.core.paths import refuse_output_over_inputs
        from usdrig.preview.image import check_image_path

        check_image_path(args.preview)
        refuse_output_over_inputs(args.preview, [args.model])
    read = _read_options(args)
    rep = inspect_model(args.model, args.components, graph=args.graph, read=read)
    if args.preview is not None:
        from usdrig.api import preview_model

        preview_model(args.model, args.preview, components=args.components, read=read)
        print(f"usdrig: wrote {args.preview}", file=sys.stderr)
    if args.json:
        print(json.dumps(rep, indent=1, sort_keys=True))
    else:
        print(format_report(rep))
    return 0


def cmd_rig(args: argparse.Namespace) -> int:
    from usdrig.api import Options, rig

    con = Console(args.quiet)
    res = rig(
        args.model,
        output=args.out,
        options=Options(
            components=args.components,
            epsilon=args.epsilon,
            ground=args.ground == "floor",
            read=_read_options(args),
        ),
        as_layer=args.as_layer,
        progress=con.progress,
    )
    for w in res.warnings:
        con.warn(w)
    info = res.rig.info
    con.progress(
        f"wrote {args.out}: {info['components']} components, {res.rig.n_joints} joints, "
        f"{info['contact_edges']} contact and {info['proximity_edges']} proximity edges, "
        f"{len(res.warnings)} warnings"
    )
    return 0


def cmd_motion(args: argparse.Namespace) -> int:
    from usdrig.usd.motion_stage import MotionOptions, write_motion

    con = Console(args.quiet)
    opts = MotionOptions(
        motion_up_axis=args.motion_up_axis,
        motion_meters_per_unit=args.motion_meters_per_unit,
        up_axis=args.up_axis,
        meters_per_unit=args.meters_per_unit,
    )
    res = write_motion(args.bvh, args.out, opts, progress=con.progress, read=_read_options(args))
    for w in res.warnings:
        con.warn(w)
    con.progress(
        f"wrote {args.out}: {len(res.joints)} joints, {res.frames} frames at "
        f"{res.fps:g} fps, {len(res.warnings)} warnings"
    )
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    from usdrig.checks.run import check_file
    from usdrig.checks.validate import counts
    from usdrig.errors import InputError

    if (args.in_place or args.output) and not args.fix:
        raise InputError("--in-place and -o/--output only go with --fix")
    if args.output and len(args.stages) > 1:
        raise InputError("-o/--output takes one STAGE", hint="use --in-place or the default names")
    code, files, total = 0, [], counts([])
    for path in args.stages:
        try:
            held = _confined(path, args)  # noqa: F841  (held open while the file is checked)
            res = check_file(path, fix=args.fix, in_place=args.in_place, out=args.output)
        except UsdrigError as err:
            code = max(code, err.exit_code)
            files.append({"file": path, "error": err.one_line()})
            if not args.json:
                print(f"usdrig: error: {err.one_line()}", file=sys.stderr)
            continue
        files.append(res.to_json())
        n = counts(list(res.findings))
        total = {k: total.get(k, 0) + v for k, v in n.items()}
        code = max(code, int(res.failed(args.strict)))
        if args.json:
            continue
        if res.fix is not None:
            for c in res.fix.changes:
                print(f"{path}: {c.one_line()}")
            if res.fix.written:
                k = res.fix.n_fixed
                changes = f"{k} change{'' if k == 1 else 's'}"
                print(f"{path}: wrote {res.fix.output} ({changes}); checking it")
            else:
                print(f"{path}: nothing to fix, left unchanged; checking it")
        shown = res.fix.output if res.fix is not None else path
        for f in res.findings:
            print(f"{shown}: {f.one_line()}")
        tally = ", ".join(f"{n[k]} {k}{'' if n[k] == 1 else 's'}" for k in ("error", "warning"))
        print(f"{shown}: {tally}")
    if args.json:
        doc = {"files": files, "counts": total, "strict": args.strict, "exit_code": code}
        print(json.dumps(doc, indent=1, sort_keys=True))
    return code


def _confined(path: str, args: argparse.Namespace) -> list:
    """With --confine, the stage's layers, each checked to lie inside before it was read.

    The two checks the readers make (usdrig.io.usd_confine): every layer and
    value clip the layers name is checked before it is opened; then the stage
    is composed from them and every layer it uses, and every clip asset of its
    prims, is checked before any value is read. The caller holds the returned
    layers and stage while the file is checked or drawn, so that the stage it
    opens finds the same layers open and reads nothing that was not checked.
    """
    if not args.confine or not os.path.isfile(path):
        return []
    from usdrig.checks.validate import open_stage
    from usdrig.io.usd_confine import confined_layers, refuse_unconfined_layers

    held: list = confined_layers(path, args.confine)
    stage = open_stage(path)
    refuse_unconfined_layers(stage, path, args.confine)
    return [*held, stage]


def cmd_demo(args: argparse.Namespace) -> int:
    from usdrig.api import rig
    from usdrig.core.paths import refuse_output_over_inputs
    from usdrig.demo import write_demo_inputs
    from usdrig.usd.motion_stage import write_motion
    from usdrig.usd.stage import check_output_path

    con = Console(args.quiet)
    folder = args.inputs or (
        os.path.dirname(args.out) or "." if args.out is not None else "usdrig-demo"
    )
    out = args.out or os.path.join(folder, "robot_walk.usda")
    walk_usda = os.path.join(folder, "walk.usda")
    rest_usda = os.path.join(folder, "robot_rig.usda")
    map_json = os.path.join(folder, "robot_walk.map.json")
    # OUT may not be (a link to) one of the files the demo writes beside it.
    refuse_output_over_inputs(
        out,
        [os.path.join(folder, "robot.glb"), os.path.join(folder, "walk.bvh")],
        outputs=[walk_usda, rest_usda, map_json],
    )
    os.makedirs(folder, exist_ok=True)
    check_output_path(out)  # a bad extension fails before any work
    robot, walk = write_demo_inputs(folder)
    con.progress(f"wrote {robot} and {walk}")
    res = write_motion(walk, walk_usda, progress=con.progress)
    for w in res.warnings:
        con.warn(w)
    rest = rig(robot, output=rest_usda)
    for w in rest.warnings:
        con.warn(w)
    con.progress(f"wrote {walk_usda} (the walk alone) and {rest.output} (the rig at rest)")
    # The main job with its own defaults, as `usdrig ROBOT WALK OUT --mapping-out M` runs it.
    job = main_job_parser().parse_args([str(robot), str(walk), out, "--mapping-out", map_json])
    code = run_main_job(job, con)
    print(out)
    return code


def main_job_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="usdrig",
        usage="usdrig IN MOTION OUT [options]",
        description="The main job: rig IN (a multi-part glTF/GLB or USD model), map its "
        "skeleton onto MOTION's (a BVH clip), retarget the clip and write OUT: the rigged "
        "model with the retargeted SkelAnimation bound, time codes = frames at the clip's "
        "rate. The Skeleton's usdrig:sourceJoints names the clip joint driving each joint.",
        epilog="examples:\n  usdrig robot.glb walk.bvh robot_walk.usda\n"
        "  usdrig robot.glb walk.bvh robot_walk.glb            # glTF for engines and the web\n"
        "  usdrig BrainStem.glb walk.bvh out.usdc --mapping-out map.json\n"
        "  usdrig BrainStem.glb walk.bvh out.usdc --mapping map.json   # edited mapping\n"
        "  usdrig tank.glb zombie.bvh tank.usda --motion-up-axis Z --root-motion in-place",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("model", metavar="IN", help="a .gltf, .glb, .usd, .usda, .usdc or .usdz file")
    p.add_argument("motion", metavar="MOTION", help="a .bvh clip")
    p.add_argument(
        "out",
        metavar="OUT",
        help="output .usda, .usdc, .usd or .usdz (UsdSkel), or .glb or .gltf (glTF 2.0 with "
        "one skin and the clip as one animation); the extension chooses the format",
    )
    _add_components(p)
    _add_epsilon(p)
    _add_ground(p)
    p.add_argument(
        "--mapping",
        metavar="MAP.json",
        default=None,
        help="a mapping file (from --mapping-out, maybe edited): its joints override the "
        "automatic mapping",
    )
    p.add_argument(
        "--mapping-out", metavar="MAP.json", default=None, help="write the mapping used as JSON"
    )
    _add_motion_options(p)
    p.add_argument(
        "--preview",
        default=None,
        metavar="OUT.png",
        help="also draw the result as a contact sheet (8 frames, front and side views)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument("--debug", action="store_true", help="show a traceback on unexpected errors")
    _add_read(p, model=True, clip=True)
    return p


def _add_motion_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--root-motion",
        choices=("full", "in-place", "none"),
        default="full",
        help="full: the model travels as the clip does (default); in-place: only the "
        "vertical bob; none: the root stays put",
    )
    p.add_argument(
        "--motion-up-axis",
        choices=("auto", "Y", "Z"),
        default="auto",
        help="up axis of the clip (default auto: detected from the skeleton, Y if unsure)",
    )
    _add_facing(
        p,
        "the axis of the model's file its front faces (default auto: the format's "
        "convention, +Z for glTF and Y-up USD, -Y for Z-up USD, unless the model's mirror "
        "plane and feet say it faces along its other horizontal axis)",
    )
    p.add_argument(
        "--joint-limits",
        choices=("geometry", "meeting-points", "none"),
        default="geometry",
        help="geometry: a joint turns only as far as its parts do not lift off its "
        "parent's; they may sink in or slide along (default); meeting-points: only as "
        "far as the points where they meet stay together; none: every joint turns as "
        "the clip says",
    )


def run_main_job(args: argparse.Namespace, con: Console) -> int:
    """Rig, map, retarget and write; print the summary."""
    from usdrig.api import Options, rig

    if args.preview is not None:  # a bad image name is refused before any work
        from usdrig.core.paths import refuse_output_over_inputs
        from usdrig.preview.image import check_image_path

        check_image_path(args.preview)
        refuse_output_over_inputs(
            args.preview,
            [args.model, args.motion, args.mapping],
            outputs=[args.out, args.mapping_out],
        )
    res = rig(
        args.model,
        args.motion,
        output=args.out,
        options=Options(
            components=args.components,
            epsilon=args.epsilon,
            ground=args.ground == "floor",
            motion_up_axis=args.motion_up_axis,
            root_motion=args.root_motion,
            joint_limits=args.joint_limits,
            facing=args.facing,
            read=_read_options(args),
        ),
        mapping=args.mapping,
        mapping_output=args.mapping_out,
        progress=con.progress,
    )
    for w in res.warnings:
        con.warn(w)
    an = res.animated
    assert an is not None and res.mapping is not None
    mf = an.motion_frame
    con.progress(f"model: faces {an.rig_frame.facing} ({an.rig_frame.facing_source})")
    con.progress(
        f"clip: up {mf.up_axis} ({mf.up_source}), "
        f"{'rest pose' if mf.reference_frame < 0 else f'frame {mf.reference_frame}'} as "
        f"reference, scale {an.retargeted.scale:.4g} model units per clip unit"
    )
    info = res.rig.info
    frames = an.retargeted.animation.n_frames
    rt = an.retargeted
    most = (
        f" (up to {float(rt.held_degrees.max()):.0f} degrees)"
        if rt.limited_joints and rt.held_degrees is not None
        else ""
    )
    summary = (
        f"wrote {args.out}: {info['components']} components, {res.rig.n_joints} joints, "
        f"{res.mapping.n_mapped} mapped, {rt.limited_joints} held back by joint "
        f"limits{most}, {frames} frames at {rt.animation.fps:g} fps, "
        f"{len(res.warnings)} warnings"
    )
    if args.preview is not None:
        from usdrig.api import preview
        from usdrig.usd.stage import GLTF_EXTENSIONS

        # A glTF output is drawn from the UsdSkel stage it was laid out from.
        gltf = os.path.splitext(args.out)[1].lower() in GLTF_EXTENSIONS
        preview(res.stage if gltf else args.out, args.preview, progress=con.progress)
        summary += f"; preview {args.preview}"
    if not con.quiet:
        print(f"usdrig: {summary}", file=sys.stderr, flush=True)
    return 0


def cmd_main_job(argv: Sequence[str]) -> int:
    args = main_job_parser().parse_args(argv)
    return run_main_job(args, Console(args.quiet))


def cmd_preview(args: argparse.Namespace) -> int:
    from usdrig.api import preview

    con = Console(args.quiet)
    held = _confined(args.stage, args)  # noqa: F841  (held open while the stage is drawn)
    res = preview(
        args.stage,
        args.out,
        frames=args.frames,
        times=args.times,
        views=args.views,
        size=args.size,
        skeleton=args.skeleton,
        color=args.color,
        sequence=args.sequence,
        progress=con.progress,
        facing=args.facing,
    )
    h, w = res.pixels.shape[:2]
    what = args.sequence if args.sequence is not None else args.out
    con.progress(
        f"wrote {what}: {len(res.outputs)} image(s), {len(res.times)} frames x "
        f"{len(res.views)} views" + ("" if args.sequence else f", {w}x{h} pixels")
    )
    return 0


def cmd_batch(args: argparse.Namespace) -> int:
    from usdrig.api import Options, batch
    from usdrig.batch.engine import Progress
    from usdrig.batch.report import counts

    show = None if args.quiet else Progress(sys.stderr)
    rows = batch(
        args.models,
        args.motion,
        args.out,
        model_list=args.model_list,
        options=Options(
            components=args.components,
            epsilon=args.epsilon,
            ground=args.ground == "floor",
            motion_up_axis=args.motion_up_axis,
            root_motion=args.root_motion,
            joint_limits=args.joint_limits,
            facing=args.facing,
            read=_read_options(args),
        ),
        jobs=args.jobs,
        scheduler=args.scheduler,
        timeout=args.timeout,
        force=args.force,
        fmt=args.format,
        progress=show,
        started=None if show is None else show.started,
    )
    n = counts(rows)
    bad = len(rows) - n["ok"] - n["skipped"]
    if not args.quiet:
        tally = ", ".join(f"{v} {k}" for k, v in n.items() if v)
        report = os.path.join(args.out, "report.csv")
        print(f"usdrig batch: {len(rows)} tasks: {tally}; report {report}", file=sys.stderr)
    return 1 if bad else 0


COMMANDS = {
    "batch": cmd_batch,
    "inspect": cmd_inspect,
    "preview": cmd_preview,
    "rig": cmd_rig,
    "motion": cmd_motion,
    "check": cmd_check,
    "demo": cmd_demo,
}


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv or os.environ.get("USDRIG_DEBUG") == "1"
    with warnings.catch_warnings():
        # numpy's floating-point RuntimeWarnings (overflow in a crafted file's huge
        # numbers) are not messages for users: every result that matters is checked
        # for NaN and infinity and reported as one line (docs/reliability.md).
        if not debug:
            warnings.simplefilter("ignore", RuntimeWarning)
        return _main(argv, debug)


def _main(argv: list[str], debug: bool) -> int:
    argv = joined_facing(argv)
    try:
        first = next((a for a in argv if not a.startswith("-")), None)
        if first is not None and first not in SUBCOMMANDS:
            return cmd_main_job(argv)
        parser = build_parser()
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return 0
        return COMMANDS[args.command](args)
    except UsdrigError as err:
        print(f"usdrig: error: {err.one_line()}", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt:
        print("usdrig: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug, not bad input
        if debug:
            raise
        print(
            f"usdrig: internal error: {type(exc).__name__}: {exc}; "
            "rerun with --debug and report it",
            file=sys.stderr,
        )
        return 3


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
