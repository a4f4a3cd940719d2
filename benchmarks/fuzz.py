"""Fuzzing usdrig's readers and commands with mutated real files.

Each case takes a real file of the shared test data (a GLB, a glTF with its
.bin, a BVH clip, a USD text or crate layer) or a GLB built in code at the
start of the run (Draco-compressed, sequential and edgebreaker: no shared
model uses Draco), mutates it (bit flips,
truncation at a structural boundary, a duplicated or dropped chunk, line or
token, a number replaced by NaN, infinity, a huge or a negative value, a JSON
field removed or given the wrong type), writes it to a fresh folder and runs a
command on it through ``usdrig.cli.main`` in a worker process. A case passes
when:

* the exit code is 0 or 2 (``check``: 0, 1 for findings, or 2);
* on failure stderr is exactly one line, ``usdrig: error: ...``, with no
  traceback and no "internal error";
* it ends within the per-case time limit (a hung worker is killed);
* no output file, and no temporary file, is left behind on failure;
* the input's bytes are unchanged.

Anything else is a finding. The worker survives Python exceptions; a crash of
native code (a segfault) or a hang is a finding too, and the worker is
restarted.

``tests/test_fuzz.py`` runs a bounded, derandomised number of hypothesis
examples per reader in CI. This script runs for a given time on a machine with
time and prints the count of cases and the findings::

    python benchmarks/fuzz.py --minutes 10 [--data DIR] [--seed 0] [--json out.json]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import random
import re
import select
import shutil
import struct
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

# ---------------------------------------------------------------------------- seeds

# (kind, path under the shared data, files that must sit beside it)
SEEDS: dict[str, list[tuple[str, tuple[str, ...]]]] = {
    "glb": [
        ("meshes/rigged-simple/RiggedSimple.glb", ()),
        ("meshes/kenney-platformer/character.glb", ()),
    ],
    "gltf": [("meshes/antique-camera/AntiqueCamera.gltf", ("AntiqueCamera.bin",))],
    "bvh": [
        ("motion/edge/simple_two_joints.bvh", ()),
        ("motion/edge/four_rotation_orders.bvh", ()),
        ("motion/edge/two_roots.bvh", ()),
        ("motion/clips/walk01.bvh", ()),
    ],
    "usda": [("meshes/usd-mini-car-kit/assets/wheels/wheelNormal/geo/wheelNormalGeo.usda", ())],
    "usdc": [("meshes/usd-mini-car-kit/assets/wheels/wheelVintage/geo/wheelVintageGeo.usd", ())],
}

# Kinds whose seed files are built in code at the start of a run (no third-party
# data is copied into the repository): (kind, file name in the generated folder).
GENERATED: dict[str, list[tuple[str, tuple[str, ...]]]] = {
    "draco": [("draco-sequential.glb", ()), ("draco-edgebreaker.glb", ())],
}
# The format the mutators see for each generated kind.
FORMAT = {"draco": "glb"}


def _box(centre: tuple[float, float, float]) -> tuple[list, list]:
    x, y, z = centre
    pts = [[x + dx, y + dy, z + dz] for dz in (0, 1) for dy in (0, 1) for dx in (0, 1)]
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = [t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))]
    return pts, tris


def draco_glb(path: Path, compression_level: int) -> Path:
    """A GLB of three separate boxes in one Draco-compressed primitive, written to *path*.

    compression_level 0 encodes sequentially, 7 with edgebreaker.
    """
    import DracoPy
    import numpy as np

    pts: list = []
    faces: list = []
    for i in range(3):
        p, t = _box((3.0 * i, 0.0, 0.0))
        faces += [[a + len(pts), b + len(pts), c + len(pts)] for a, b, c in t]
        pts += p
    payload = bytes(
        DracoPy.encode(
            np.array(pts, np.float32),
            np.array(faces, np.uint32),
            compression_level=compression_level,
        )
    )
    decoded = DracoPy.decode(payload)
    n_points = len(np.asarray(decoded.points).reshape(-1, 3))
    payload += b"\0" * (-len(payload) % 4)
    ext = "KHR_draco_mesh_compression"
    doc = {
        "asset": {"version": "2.0", "generator": "usdrig fuzz"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": "boxes"}],
        "meshes": [
            {
                "primitives": [
                    {
                        "attributes": {"POSITION": 0},
                        "indices": 1,
                        "extensions": {ext: {"bufferView": 0, "attributes": {"POSITION": 0}}},
                    }
                ]
            }
        ],
        "accessors": [
            {
                "componentType": 5126,
                "count": n_points,
                "type": "VEC3",
                "min": [0.0, 0.0, 0.0],
                "max": [7.0, 1.0, 1.0],
            },
            {"componentType": 5125, "count": 3 * len(faces), "type": "SCALAR"},
        ],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": len(payload)}],
        "buffers": [{"byteLength": len(payload)}],
        "extensionsUsed": [ext],
        "extensionsRequired": [ext],
    }
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    body = struct.pack("<II", len(text), 0x4E4F534A) + text
    body += struct.pack("<II", len(payload), 0x004E4942) + payload
    path.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body)
    return path


def write_generated_seeds(folder: Path) -> Path:
    """The seed files of GENERATED, built in *folder*; returns *folder*."""
    draco_glb(folder / "draco-sequential.glb", 0)
    draco_glb(folder / "draco-edgebreaker.glb", 7)
    return folder


def seed_file(kind: str, index: int, data_dir: Path, generated: Path | None) -> tuple[Path, tuple]:
    """The seed file *index* (wrapped) of *kind* and the files that must sit beside it."""
    if kind in GENERATED:
        if generated is None:
            raise ValueError(f"{kind} seeds are generated: pass the generated folder")
        rel, beside = GENERATED[kind][index % len(GENERATED[kind])]
        return generated / rel, beside
    rel, beside = SEEDS[kind][index % len(SEEDS[kind])]
    return data_dir / rel, beside


def kinds() -> list[str]:
    return sorted([*SEEDS, *GENERATED])


SPECIAL_NUMBERS = ("nan", "inf", "-inf", "1e308", "1e400", "-1", "-2147483649", "4294967296")
JSON_SPECIALS = ("NaN", "Infinity", "-Infinity", "1e308", "1e400", "-1", "4294967296", "1.5")
WRONG_TYPES: tuple = ("x", [], {}, -1, 1.5, True, None, 2**40)
_NUMBER = re.compile(rb"[-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?")


# ---------------------------------------------------------------------------- mutators


def _boundaries(data: bytes, kind: str) -> list[int]:
    """Offsets where a structure of the format begins or ends."""
    if kind == "glb" and len(data) >= 20:
        out = [0, 4, 8, 12, 20]
        off = 12
        while off + 8 <= len(data):
            (n,) = struct.unpack_from("<I", data, off)
            out += [off, off + 8, min(off + 8 + n, len(data))]
            off += 8 + n
        return sorted(set(o for o in out if o <= len(data)))
    if kind in ("gltf", "bvh", "usda"):
        marks = b"{}[],\n:" if kind == "gltf" else b"{}\n()[]"
        return [i for i, c in enumerate(data) if c in marks] or [0]
    return list(range(0, len(data), max(1, len(data) // 256)))  # crate: spread offsets


def flip_bits(data: bytes, rng: random.Random, kind: str) -> bytes:
    b = bytearray(data)
    for _ in range(rng.randint(1, 8)):
        i = rng.randrange(len(b))
        b[i] ^= 1 << rng.randrange(8)
    return bytes(b)


def truncate(data: bytes, rng: random.Random, kind: str) -> bytes:
    return data[: rng.choice(_boundaries(data, kind))]


def _units(data: bytes, kind: str) -> list[tuple[int, int]]:
    """(start, end) of the chunks, lines or elements of a file."""
    if kind == "glb":
        b = _boundaries(data, kind)
        return [(b[i], b[i + 1]) for i in range(len(b) - 1)]
    if kind == "usdc":
        step = max(1, len(data) // 64)
        return [(i, min(i + step, len(data))) for i in range(0, len(data), step)]
    out, start = [], 0
    for m in re.finditer(rb"\n", data):
        out.append((start, m.end()))
        start = m.end()
    if start < len(data):
        out.append((start, len(data)))
    return out or [(0, len(data))]


def duplicate_chunk(data: bytes, rng: random.Random, kind: str) -> bytes:
    s, e = rng.choice(_units(data, kind))
    return data[:e] + data[s:e] + data[e:]


def drop_chunk(data: bytes, rng: random.Random, kind: str) -> bytes:
    s, e = rng.choice(_units(data, kind))
    return data[:s] + data[e:]


def replace_number(data: bytes, rng: random.Random, kind: str) -> bytes:
    """A number of the text (or of a GLB's JSON) replaced by NaN, inf, a huge or negative value."""
    if kind == "glb":
        return _glb_json_edit(data, rng, _json_number)
    if kind == "usdc":  # a binary float replaced by NaN or infinity
        b = bytearray(data)
        i = rng.randrange(0, max(1, len(b) - 8), 4)
        b[i : i + 4] = struct.pack("<f", rng.choice((float("nan"), float("inf"), -3.4e38)))
        return bytes(b)
    matches = list(_NUMBER.finditer(data))
    if not matches:
        return data
    m = rng.choice(matches)
    pool = JSON_SPECIALS if kind == "gltf" else SPECIAL_NUMBERS
    return data[: m.start()] + rng.choice(pool).encode() + data[m.end() :]


def _walk(obj, path=()):
    yield path, obj
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _walk(v, (*path, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _walk(v, (*path, i))


def _json_field(doc, rng: random.Random):
    """Remove a field of the JSON, or give it a value of the wrong type."""
    spots = [(p, v) for p, v in _walk(doc) if p]
    path, _ = rng.choice(spots)
    parent = doc
    for k in path[:-1]:
        parent = parent[k]
    if isinstance(parent, dict) and rng.random() < 0.5:
        del parent[path[-1]]
    else:
        parent[path[-1]] = rng.choice(WRONG_TYPES)
    return doc


def _json_number(doc, rng: random.Random):
    spots = [p for p, v in _walk(doc) if p and type(v) in (int, float)]
    if not spots:
        return doc
    path = rng.choice(spots)
    parent = doc
    for k in path[:-1]:
        parent = parent[k]
    parent[path[-1]] = rng.choice(
        (float("nan"), float("inf"), -float("inf"), 1e308, -1, 2**31, 2**53, -(2**40))
    )
    return doc


def _glb_json_edit(data: bytes, rng: random.Random, edit) -> bytes:
    if len(data) < 20:
        return data
    (n,) = struct.unpack_from("<I", data, 12)
    try:
        doc = json.loads(data[20 : 20 + n])
    except ValueError:
        return data
    text = json.dumps(edit(doc, rng)).encode()
    text += b" " * (-len(text) % 4)
    rest = data[20 + n :]
    body = struct.pack("<II", len(text), 0x4E4F534A) + text + rest
    return struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body


def json_field(data: bytes, rng: random.Random, kind: str) -> bytes:
    """A JSON field removed or given the wrong type (glTF and GLB)."""
    if kind == "glb":
        return _glb_json_edit(data, rng, _json_field)
    if kind != "gltf":
        return drop_token(data, rng, kind)
    try:
        doc = json.loads(data)
    except ValueError:
        return data
    return json.dumps(_json_field(doc, rng)).encode()


def drop_token(data: bytes, rng: random.Random, kind: str) -> bytes:
    """A whitespace-separated token dropped (BVH, usda; other formats: a byte)."""
    if kind in ("glb", "usdc", "gltf"):
        i = rng.randrange(len(data))
        return data[:i] + data[i + 1 :]
    toks = list(re.finditer(rb"\S+", data))
    m = rng.choice(toks)
    return data[: m.start()] + data[m.end() :]


def repeat_token(data: bytes, rng: random.Random, kind: str) -> bytes:
    """A token repeated (BVH, usda; other formats: a byte)."""
    if kind in ("glb", "usdc", "gltf"):
        i = rng.randrange(len(data))
        return data[: i + 1] + data[i : i + 1] * rng.randint(1, 4) + data[i + 1 :]
    toks = list(re.finditer(rb"\S+", data))
    m = rng.choice(toks)
    return data[: m.end()] + b" " + m.group(0) + data[m.end() :]


def draco_header(data: bytes, rng: random.Random, kind: str) -> bytes:
    """A byte of a Draco payload's header or connectivity counts (the 24 bytes after its
    magic) replaced, or its counts set to huge varints; without a payload, bit flips."""
    at = data.find(b"DRACO")
    if at < 0:
        return flip_bits(data, rng, kind)
    b = bytearray(data)
    if rng.random() < 0.5:
        i = at + 5 + rng.randrange(min(24, len(b) - at - 5))
        b[i] = rng.randrange(256)
        return bytes(b)
    # 0xff 0xff 0xff 0xff 0x0f is the varint 2**32 - 1; shift it over the counts.
    start = at + 11 + rng.randrange(3)
    huge = b"\xff\xff\xff\xff\x0f"
    b[start : start + len(huge)] = huge
    return bytes(b[: len(data)])


MUTATORS = {
    "flip_bits": flip_bits,
    "truncate": truncate,
    "duplicate_chunk": duplicate_chunk,
    "drop_chunk": drop_chunk,
    "replace_number": replace_number,
    "json_field": json_field,
    "drop_token": drop_token,
    "repeat_token": repeat_token,
}


# Mutators for one kind only: they apply to a format feature the other seeds lack.
KIND_MUTATORS = {"draco": {"draco_header": draco_header}}


def mutators_for(kind: str) -> list[str]:
    return sorted([*MUTATORS, *KIND_MUTATORS.get(kind, {})])


def mutate(data: bytes, kind: str, mutator: str, seed: int) -> bytes:
    """*data* mutated by *mutator*, deterministically for *seed*."""
    if not data:
        return data
    table = {**MUTATORS, **KIND_MUTATORS.get(kind, {})}
    return table[mutator](data, random.Random(seed), FORMAT.get(kind, kind))


# ---------------------------------------------------------------------------- commands

# Per kind, the commands that take such a file; {in} is the mutated file, {out}
# the output, {clip} and {model} good companions (the demo walk and robot).
COMMANDS: dict[str, list[list[str]]] = {
    "glb": [["inspect", "{in}"], ["rig", "{in}", "{out}.usda", "--quiet"]],
    "gltf": [["inspect", "{in}"]],
    "bvh": [["motion", "{in}", "{out}.usda", "--quiet"]],
    "usda": [["inspect", "{in}"], ["check", "{in}", "--fix", "-o", "{out}.usda"]],
    "usdc": [["inspect", "{in}"], ["check", "{in}"]],
    "draco": [["inspect", "{in}"], ["rig", "{in}", "{out}.usda", "--quiet"]],
}
MAIN_JOB = {
    "glb": ["{in}", "{clip}", "{out}.usda", "--quiet"],
    "draco": ["{in}", "{clip}", "{out}.usda", "--quiet"],
    "bvh": ["{model}", "{in}", "{out}.usda", "--quiet"],
}


@dataclass
class Result:
    code: int | None  # None: the worker died or hung
    stderr: str
    seconds: float
    crash: str = ""  # a Python traceback from the worker, or "hang", "died"


@dataclass
class Finding:
    kind: str
    mutator: str
    seed: int
    argv: list[str]
    problem: str

    def one_line(self) -> str:
        return f"{self.kind} {self.mutator} seed={self.seed} {' '.join(self.argv)}: {self.problem}"


WORKER = r"""
import io, json, os, sys, tempfile, traceback
from usdrig.cli import main
err_file = tempfile.TemporaryFile(mode="w+b")
real_out = os.fdopen(os.dup(1), "w")
os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
for line in sys.stdin:
    argv = json.loads(line)
    err_file.seek(0); err_file.truncate()
    saved = os.dup(2); os.dup2(err_file.fileno(), 2)
    sys.stderr = io.StringIO(); sys.stdout = io.StringIO()
    crash = ""
    try:
        code = main(argv)
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else 2
    except BaseException:
        code, crash = None, traceback.format_exc()
    text = sys.stderr.getvalue()
    sys.stderr.flush(); os.dup2(saved, 2); os.close(saved)
    sys.stderr = sys.__stderr__
    err_file.seek(0)
    text += err_file.read().decode("utf-8", "replace")
    real_out.write(json.dumps({"code": code, "stderr": text, "crash": crash}) + "\n")
    real_out.flush()
"""


class Worker:
    """A python process that runs ``usdrig.cli.main`` on one argv per line, restarted if it dies."""

    def __init__(self, timeout: float) -> None:
        self.timeout = timeout
        self.proc: subprocess.Popen | None = None

    def _start(self) -> subprocess.Popen:
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
        return subprocess.Popen(
            [sys.executable, "-c", WORKER],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
            env=env,
        )

    def run(self, argv: list[str]) -> Result:
        if self.proc is None or self.proc.poll() is not None:
            self.proc = self._start()
        t0 = time.perf_counter()
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(json.dumps(argv) + "\n")
        self.proc.stdin.flush()
        ready, _, _ = select.select([self.proc.stdout], [], [], self.timeout)
        if not ready:
            self.close()
            return Result(None, "", time.perf_counter() - t0, "hang")
        line = self.proc.stdout.readline()
        dt = time.perf_counter() - t0
        if not line:
            code = self.proc.wait()
            self.proc = None
            return Result(None, "", dt, f"died (exit {code})")
        rep = json.loads(line)
        return Result(rep["code"], rep["stderr"], dt, rep["crash"])

    def close(self) -> None:
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait()
            self.proc = None


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def run_case(
    worker: Worker,
    data_dir: Path,
    kind: str,
    seed_index: int,
    mutator: str,
    seed: int,
    command: list[str],
    companions: dict[str, str],
    generated: Path | None = None,
) -> tuple[Finding | None, Result]:
    """Mutate one seed file, run one command on it, and check every promise.

    *generated*: the folder of :func:`write_generated_seeds`, for the GENERATED kinds.
    """
    src, beside = seed_file(kind, seed_index, data_dir, generated)
    with tempfile.TemporaryDirectory(prefix="usdrig-fuzz-") as tmp:
        work = Path(tmp) / "in"
        outdir = Path(tmp) / "out"
        work.mkdir()
        outdir.mkdir()
        for name in beside:
            shutil.copy(src.parent / name, work / name)
        path = work / src.name
        path.write_bytes(mutate(src.read_bytes(), kind, mutator, seed))
        inputs = {p: _digest(p) for p in work.iterdir()}
        out = str(outdir / "out")
        argv = [a.format(**{"in": str(path), "out": out, **companions}) for a in command]
        res = worker.run(argv)
        problem = _problem(argv, res, outdir, inputs)
        finding = Finding(kind, mutator, seed, argv, problem) if problem else None
        return finding, res


def _problem(argv: list[str], res: Result, outdir: Path, inputs: dict[Path, str]) -> str:
    if res.crash:
        last = res.crash.strip().splitlines()[-1] if res.crash.strip() else res.crash
        return f"crash: {last}"
    allowed = (0, 1, 2) if argv[0] == "check" else (0, 2)
    if res.code not in allowed:
        return f"exit {res.code}: {res.stderr.strip()[:300]}"
    lines = res.stderr.strip().splitlines()
    if "Traceback" in res.stderr or "internal error" in res.stderr:
        return f"traceback or internal error: {res.stderr.strip()[-300:]}"
    if res.code == 2:
        if len(lines) != 1 or not lines[0].startswith("usdrig: error: "):
            return f"error is not one line: {res.stderr.strip()[:300]!r}"
        left = sorted(p.name for p in outdir.iterdir())
        if left:
            return f"output left after failure: {left}"
    elif any(p.name.startswith(".") for p in outdir.iterdir()):
        return "temporary file left"
    changed = [p.name for p, h in inputs.items() if not p.exists() or _digest(p) != h]
    if changed:
        return f"input modified: {changed}"
    return ""


@dataclass
class Campaign:
    """Counts of one fuzzing run."""

    cases: int = 0
    by_kind: dict[str, int] = field(default_factory=dict)
    exits: dict[str, int] = field(default_factory=dict)
    findings: list[Finding] = field(default_factory=list)
    seconds: float = 0.0


def demo_companions(folder: Path) -> dict[str, str]:
    """The demo robot and walk, good inputs for the main job beside a fuzzed one."""
    from usdrig.demo import write_demo_inputs

    robot, walk = write_demo_inputs(folder)
    return {"model": str(robot), "clip": str(walk)}


def campaign(data_dir: Path, minutes: float, seed: int, timeout: float) -> Campaign:
    rng = random.Random(seed)
    camp = Campaign()
    worker = Worker(timeout)
    t_end = time.perf_counter() + minutes * 60
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="usdrig-fuzz-demo-") as demo:
        companions = demo_companions(Path(demo))
        generated = write_generated_seeds(Path(demo))
        try:
            while time.perf_counter() < t_end:
                kind = rng.choice(kinds())
                commands = COMMANDS[kind] + ([MAIN_JOB[kind]] if kind in MAIN_JOB else [])
                command = rng.choice(commands)
                mutator = rng.choice(mutators_for(kind))
                case_seed = rng.randrange(2**32)
                finding, res = run_case(
                    worker,
                    data_dir,
                    kind,
                    rng.randrange(8),
                    mutator,
                    case_seed,
                    command,
                    companions,
                    generated,
                )
                camp.cases += 1
                camp.by_kind[kind] = camp.by_kind.get(kind, 0) + 1
                key = str(res.code) if res.code is not None else res.crash.split()[0]
                camp.exits[key] = camp.exits.get(key, 0) + 1
                if finding is not None:
                    camp.findings.append(finding)
                    print(f"FINDING {finding.one_line()}", flush=True)
        finally:
            worker.close()
    camp.seconds = time.perf_counter() - t0
    return camp


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--data", default=None, help="the shared test data (default ../shared/data)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=60.0, help="seconds per case")
    ap.add_argument("--json", default=None, help="also write the summary here")
    args = ap.parse_args()
    if args.data is None:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from benchdata import default_data_dir

        data = Path(default_data_dir())
    else:
        data = Path(args.data)
    camp = campaign(data, args.minutes, args.seed, args.timeout)
    summary = {
        "cases": camp.cases,
        "seconds": round(camp.seconds, 1),
        "by_kind": dict(sorted(camp.by_kind.items())),
        "exit_codes": dict(sorted(camp.exits.items())),
        "findings": [f.one_line() for f in camp.findings],
    }
    print(json.dumps(summary, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps(summary, indent=1) + "\n")
    return 1 if camp.findings else 0


if __name__ == "__main__":
    sys.exit(main())
