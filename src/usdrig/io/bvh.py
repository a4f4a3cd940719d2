"""BVH (Biovision Hierarchy) reader: the whole format as found in the wild.

The HIERARCHY section is tokenised and read with the grammar, not with line
patterns, because real files split statements over lines (``End`` and ``Site``
on separate lines, ``Frame`` / ``Time`` / ``:`` on four lines), put several
statements on one line (``HIERARCHY ROOT Base {``), use any keyword case, tabs,
CRLF and blank lines, and may name a joint ``End``::

    file     := HIERARCHY root+ MOTION Frames [:] int Frame Time [:] float value*
    root     := ROOT name { body }
    body     := ( OFFSET x y z | CHANNELS n name*n | JOINT name { body }
                | End Site [label] { OFFSET x y z } )*

The MOTION section is parsed in one call into an ``(F, C)`` float64 array
(numpy's C text parser); only when that fails is it read line by line, to
report the exact line that is wrong.

Decisions for files that disagree with themselves (each is reported, never
silent):

- more data lines than ``Frames:`` declares: a warning naming both counts; the
  declared count is kept (the extra line is usually a stray exporter line).
- anything after the declared frames that is not whole frames of numbers (a
  footer, a partial line): ignored with a warning naming its line.
- fewer data lines than declared: :class:`~usdrig.errors.BvhError`.
- several ROOT blocks: read as a forest, with a warning naming the roots.
- a joint name used twice: renamed ``Name.001`` (then ``.002``...) with a
  warning naming both lines, as Blender's BVH importer does.
- a joint name written as several words on one line: joined with ``_``, with a
  warning, as Blender does.
- several frames on one data line: accepted when every line holds a whole
  number of frames (parsers' test files do this); a line holding a partial
  frame is an error.
"""

from __future__ import annotations

import io
import os
import re
import warnings

import numpy as np

from usdrig.errors import BvhError
from usdrig.io.clip import POSITION_CHANNELS, ROTATION_CHANNELS, SCALE_CHANNELS, Motion, Skeleton
from usdrig.io.options import DEFAULT_READ, ReadOptions, file_size_checked

__all__ = ["read_bvh", "parse_bvh"]

# Braces are tokens of their own even when glued to a word ("}}", "Hips{");
# colons are not split here because joint names contain them ("mixamorig:Hips").
_HIER_TOKEN = re.compile(r"[{}]|[^\s{}]+")
# In the MOTION header ":" is a separator that may be glued ("Frames:") or not.
_MOTION_TOKEN = re.compile(r"[{}:]|[^\s{}:]+")
_NUMBER = re.compile(
    r"[+-]?(?:\d+\.?\d*(?:[eE][+-]?\d+)?|\.\d+(?:[eE][+-]?\d+)?|nan|inf|infinity)",
    re.IGNORECASE,
)
_INT = re.compile(r"[+-]?\d+")
_KEYWORDS = frozenset({"HIERARCHY", "ROOT", "JOINT", "END", "OFFSET", "CHANNELS", "MOTION"})
_ALL_CHANNELS = POSITION_CHANNELS + ROTATION_CHANNELS + SCALE_CHANNELS
_CHANNEL_LOOKUP = {c.lower(): c for c in _ALL_CHANNELS}
_CHANNEL_HINT = "valid channel names are " + ", ".join(_ALL_CHANNELS)


def read_bvh(path: str | os.PathLike[str], read: ReadOptions = DEFAULT_READ) -> Motion:
    """Read a BVH file.

    Parameters
    ----------
    path : path-like
        The ``.bvh`` file.
    read : ReadOptions
        The limits on file size, joints and frames (:mod:`usdrig.io.options`).

    Returns
    -------
    Motion
        Skeleton (J joints, E end sites), channel layout and the clip as an
        ``(F, C)`` array; ``warnings`` lists what was read with a stated decision.

    Raises
    ------
    BvhError
        The file cannot be read or is malformed; the message names the file,
        the 1-based line, what is wrong and what to do.
    """
    p = file_size_checked(path, read)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise BvhError("file not found", file=p, hint="check the path") from None
    except IsADirectoryError:
        raise BvhError("is a folder, not a BVH file", file=p, hint="give a file path") from None
    except OSError as e:
        raise BvhError(f"cannot read file ({e.strerror})", file=p, hint="check permissions") from e
    notes: list[str] = []
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        # Old exporters write joint names in a local 8-bit code page; Latin-1
        # decodes any byte, and numbers and keywords are ASCII either way.
        text = raw.decode("latin-1")
        notes.append(f"{p}: file is not UTF-8; decoded as Latin-1")
    return _parse(text, str(p), notes, read)


def parse_bvh(text: str, file: str = "<string>", read: ReadOptions = DEFAULT_READ) -> Motion:
    """Parse BVH text; see :func:`read_bvh`.

    Parameters
    ----------
    text : str
        The whole file's text (any line endings).
    file : str
        Name used in messages and stored as ``Motion.file``.
    read : ReadOptions
        The limits on joints and frames.
    """
    return _parse(text, file, [], read)


# --------------------------------------------------------------------------- scanner


class _Scanner:
    """Tokens of ``text`` with their 1-based line numbers; always advances, so never hangs."""

    def __init__(self, text: str, file: str) -> None:
        self.text = text
        self.file = file
        self.pos = 0
        self.line = 1  # line of the last token returned

    def next(self, pattern: re.Pattern[str] = _HIER_TOKEN) -> tuple[str | None, int]:
        m = pattern.search(self.text, self.pos)
        if m is None:
            self.pos = len(self.text)
            return None, self.eof_line()
        self.line += self.text.count("\n", self.pos, m.start())
        self.pos = m.end()
        return m.group(), self.line

    def peek(self, pattern: re.Pattern[str] = _HIER_TOKEN) -> tuple[str | None, int]:
        m = pattern.search(self.text, self.pos)
        if m is None:
            return None, self.eof_line()
        return m.group(), self.line + self.text.count("\n", self.pos, m.start())

    def eof_line(self) -> int:
        """Line of the last non-blank character: where a truncated file ends."""
        end = len(self.text.rstrip())
        return 1 + self.text.count("\n", 0, end)

    def error(self, line: int, what: str, hint: str) -> BvhError:
        return BvhError(what, file=self.file, where=f"line {line}", hint=hint)


def _is_keyword(tok: str | None) -> bool:
    return tok is None or tok in "{}" or tok.upper() in _KEYWORDS


def _describe(tok: str | None) -> str:
    return "end of file" if tok is None else repr(tok)


# --------------------------------------------------------------------------- hierarchy


class _Hierarchy:
    """Joint records collected while reading HIERARCHY, in file (parent-first) order."""

    def __init__(self) -> None:
        self.names: list[str] = []
        self.parents: list[int] = []
        self.offsets: list[tuple[float, float, float] | None] = []
        self.channels: list[tuple[str, ...] | None] = []
        self.lines: list[int] = []  # line of each joint's name
        self.kinds: list[str] = []  # "ROOT" or "JOINT"
        self.end_parents: list[int] = []
        self.end_offsets: list[tuple[float, float, float]] = []
        self.first_line: dict[str, int] = {}


def _read_numbers3(sc: _Scanner, context: str) -> tuple[float, float, float]:
    values = []
    for i in range(3):
        tok, line = sc.peek()
        if tok is None or not _NUMBER.fullmatch(tok):
            if _is_keyword(tok):
                raise sc.error(
                    line,
                    f"{context} has {i} numbers before {_describe(tok)}, needs 3",
                    "write OFFSET followed by x y z",
                )
            raise sc.error(line, f"{context}: {tok!r} is not a number", "write plain decimals")
        sc.next()
        v = float(tok)
        if not np.isfinite(v):
            raise sc.error(line, f"{context} is {tok}", "OFFSET values must be finite numbers")
        values.append(v)
    tok, line = sc.peek()
    if tok is not None and _NUMBER.fullmatch(tok):
        raise sc.error(line, f"{context} has more than 3 numbers ({tok!r})", "OFFSET takes x y z")
    return values[0], values[1], values[2]


def _read_channels(sc: _Scanner, joint: str) -> tuple[str, ...]:
    tok, count_line = sc.next()
    if tok is None or not _INT.fullmatch(tok) or int(tok) < 0:
        raise sc.error(
            count_line,
            f"CHANNELS of joint {joint!r}: count {_describe(tok)} is not a whole number >= 0",
            "write CHANNELS <n> followed by n channel names",
        )
    n = int(tok)
    names: list[str] = []
    for i in range(n):
        tok, line = sc.peek()
        canonical = None if tok is None else _CHANNEL_LOOKUP.get(tok.lower())
        if canonical is None:
            if _is_keyword(tok) or _NUMBER.fullmatch(tok or ""):
                raise sc.error(
                    count_line,
                    f"CHANNELS of joint {joint!r} declares {n} channels but lists {i} "
                    f"(next is {_describe(tok)})",
                    "make the count match the channel names",
                )
            raise sc.error(line, f"unknown channel name {tok!r} in joint {joint!r}", _CHANNEL_HINT)
        if canonical in names:
            raise sc.error(
                line,
                f"channel {canonical} listed twice in joint {joint!r}",
                "each channel may appear once per joint",
            )
        sc.next()
        names.append(canonical)
    tok, _ = sc.peek()
    if tok is not None and tok.lower() in _CHANNEL_LOOKUP:
        raise sc.error(
            count_line,
            f"CHANNELS of joint {joint!r} declares {n} channels but lists more ({tok!r})",
            "make the count match the channel names",
        )
    return tuple(names)


def _open_joint(sc: _Scanner, h: _Hierarchy, kind: str, parent: int, notes: list[str]) -> int:
    """Read ``name {`` after ROOT/JOINT and add the joint; returns its index."""
    tok, line = sc.next()
    if tok is None or tok in "{}":
        raise sc.error(
            line, f"{kind} without a name (found {_describe(tok)})", f"write {kind} name {{"
        )
    parts = [tok]
    name_line = line
    while True:
        tok, line = sc.peek()
        if tok == "{":
            sc.next()
            break
        # Blender joins extra words of the name line; a word on a later line is
        # not part of the name but a statement where the brace should be.
        if _is_keyword(tok) or line != name_line:
            raise sc.error(
                line,
                f"missing '{{' after {kind} {' '.join(parts)!r} (found {_describe(tok)})",
                f"write {kind} name {{ ... }}",
            )
        sc.next()
        parts.append(tok)
    name = "_".join(parts)
    if len(parts) > 1:
        notes.append(
            f"{sc.file}: line {name_line}: joint name {' '.join(parts)!r} has spaces; "
            f"read as {name!r}"
        )
    if name in h.first_line:
        base, k = name, 1
        while (name := f"{base}.{k:03d}") in h.first_line:
            k += 1
        notes.append(
            f"{sc.file}: line {name_line}: joint name {base!r} already used on line "
            f"{h.first_line[base]}; renamed to {name!r}"
        )
    h.first_line[name] = name_line
    h.names.append(name)
    h.parents.append(parent)
    h.offsets.append(None)
    h.channels.append(None)
    h.lines.append(name_line)
    h.kinds.append(kind)
    return len(h.names) - 1


def _read_end_site(sc: _Scanner, h: _Hierarchy, joint: int) -> None:
    name = h.names[joint]
    tok, line = sc.next()
    if tok is None or tok.upper() != "SITE":
        raise sc.error(
            line,
            f"expected 'Site' after 'End' in joint {name!r}, found {_describe(tok)}",
            "an end site is written End Site { OFFSET x y z }",
        )
    site_line = line
    tok, line = sc.next()
    # Blender ignores a label after "End Site"; so do we, on the same line only.
    while tok is not None and tok != "{" and not _is_keyword(tok) and line == site_line:
        tok, line = sc.next()
    if tok != "{":
        raise sc.error(
            line,
            f"missing '{{' after End Site of joint {name!r} (found {_describe(tok)})",
            "write End Site { OFFSET x y z }",
        )
    tok, line = sc.next()
    if tok is None or tok.upper() != "OFFSET":
        raise sc.error(
            line,
            f"End Site of joint {name!r} needs OFFSET, found {_describe(tok)}",
            "write End Site { OFFSET x y z }",
        )
    offset = _read_numbers3(sc, f"OFFSET of End Site of joint {name!r}")
    tok, line = sc.next()
    if tok != "}":
        raise sc.error(
            line,
            f"missing '}}' closing End Site of joint {name!r} (found {_describe(tok)})",
            "an End Site holds only OFFSET x y z",
        )
    h.end_parents.append(joint)
    h.end_offsets.append(offset)


def _read_root(sc: _Scanner, h: _Hierarchy, notes: list[str]) -> None:
    """Read one ROOT block; iterative, so deep chains cannot exhaust the Python stack."""
    stack = [_open_joint(sc, h, "ROOT", -1, notes)]
    while stack:
        cur = stack[-1]
        name = h.names[cur]
        tok, line = sc.next()
        key = None if tok is None else tok.upper()
        if key == "OFFSET":
            if h.offsets[cur] is not None:
                raise sc.error(line, f"second OFFSET in joint {name!r}", "give OFFSET once")
            h.offsets[cur] = _read_numbers3(sc, f"OFFSET of joint {name!r}")
        elif key == "CHANNELS":
            if h.channels[cur] is not None:
                raise sc.error(line, f"second CHANNELS in joint {name!r}", "give CHANNELS once")
            h.channels[cur] = _read_channels(sc, name)
        elif key == "JOINT":
            stack.append(_open_joint(sc, h, "JOINT", cur, notes))
        elif key == "END":
            _read_end_site(sc, h, cur)
        elif tok == "}":
            if h.offsets[cur] is None:
                raise sc.error(line, f"joint {name!r} has no OFFSET", "add OFFSET x y z")
            stack.pop()
        elif tok is None or key in ("ROOT", "MOTION", "HIERARCHY"):
            raise sc.error(
                line,
                f"missing '}}' closing {h.kinds[cur]} {name!r} (opened on line {h.lines[cur]}) "
                f"before {_describe(tok)}",
                "the file is truncated or a brace is missing",
            )
        else:
            raise sc.error(
                line,
                f"unexpected {tok!r} in joint {name!r}",
                "expected OFFSET, CHANNELS, JOINT, End Site or '}'",
            )


def _read_hierarchy(sc: _Scanner, notes: list[str]) -> tuple[_Hierarchy, int]:
    """Read HIERARCHY up to and including MOTION; returns the joints and MOTION's line."""
    tok, line = sc.next()
    if tok is None or tok.upper() != "HIERARCHY":
        raise sc.error(
            line,
            f"expected HIERARCHY at the start, found {_describe(tok)}",
            "is this a BVH file?",
        )
    h = _Hierarchy()
    root_lines: list[int] = []
    while True:
        tok, line = sc.next()
        key = None if tok is None else tok.upper()
        if key == "ROOT":
            root_lines.append(line)
            _read_root(sc, h, notes)
        elif key == "MOTION":
            break
        elif tok is None:
            if not root_lines:
                raise sc.error(line, "no ROOT joint", "a BVH file needs ROOT name { ... }")
            raise sc.error(
                line,
                "missing MOTION section after the hierarchy",
                "the file is truncated; it needs MOTION, Frames: and Frame Time:",
            )
        else:
            raise sc.error(
                line,
                f"unexpected {tok!r} after the hierarchy"
                + (" (one '}' too many?)" if tok == "}" else ""),
                "expected ROOT or MOTION",
            )
    if not root_lines:
        raise sc.error(line, "no ROOT joint before MOTION", "a BVH file needs ROOT name { ... }")
    if len(root_lines) > 1:
        roots = [i for i, p in enumerate(h.parents) if p < 0]
        listed = ", ".join(f"{h.names[i]!r} (line {h.lines[i]})" for i in roots)
        notes.append(
            f"{sc.file}: {len(roots)} ROOT blocks: {listed}; read as a forest of {len(roots)} roots"
        )
    return h, line


# --------------------------------------------------------------------------- motion


def _read_motion_header(sc: _Scanner) -> tuple[int, int, str]:
    """Read ``Frames: n`` and ``Frame Time: t``; returns (n, line of n, text of t)."""
    tok, line = sc.next(_MOTION_TOKEN)
    if tok is None or tok.upper() != "FRAMES":
        raise sc.error(
            line, f"expected 'Frames:' after MOTION, found {_describe(tok)}", "write Frames: <n>"
        )
    tok, line = sc.next(_MOTION_TOKEN)
    if tok == ":":
        tok, line = sc.next(_MOTION_TOKEN)
    if tok is None or not _INT.fullmatch(tok) or int(tok) < 0:
        raise sc.error(
            line,
            f"Frames: {_describe(tok)} is not a whole number >= 0",
            "write Frames: <number of data lines>",
        )
    n_frames, frames_line = int(tok), line
    tok, line = sc.next(_MOTION_TOKEN)
    key = None if tok is None else tok.upper()
    if key == "FRAME":
        tok, line = sc.next(_MOTION_TOKEN)
        key = None if tok is None else tok.upper()
        if key != "TIME":
            raise sc.error(
                line,
                f"expected 'Time' after 'Frame', found {_describe(tok)}",
                "write Frame Time: <seconds>",
            )
    elif key != "FRAMETIME":
        raise sc.error(
            line,
            f"expected 'Frame Time:' after Frames:, found {_describe(tok)}",
            "write Frame Time: <seconds per frame>",
        )
    tok, line = sc.next(_MOTION_TOKEN)
    if tok == ":":
        tok, line = sc.next(_MOTION_TOKEN)
    if tok is None or not _NUMBER.fullmatch(tok) or not np.isfinite(float(tok)) or float(tok) <= 0:
        raise sc.error(
            line,
            f"Frame Time {_describe(tok)} is not a number > 0",
            "write Frame Time: <seconds per frame>, e.g. 0.0333333 for 30 fps",
        )
    return n_frames, frames_line, tok


def _data_line_numbers(rest: str, base_line: int, n_channels: int) -> np.ndarray:
    """(R,) file line of every frame in ``rest`` (error path only: per-line Python)."""
    out: list[int] = []
    for k, row in enumerate(rest.split("\n")):
        n = len(row.split())
        if n:
            out.extend([base_line + k] * max(1, n // max(n_channels, 1)))
    return np.asarray(out, np.int64)


def _bad_row(sc: _Scanner, line: int, toks: list[str], c: int, last: bool) -> BvhError | None:
    """The error of one data line, or None if it holds whole frames of numbers."""
    for t in toks:
        if not _NUMBER.fullmatch(t):
            return sc.error(
                line,
                f"non-numeric value {t!r} in MOTION data",
                "data lines hold only numbers, one per channel",
            )
    if c and len(toks) % c == 0:
        return None
    if last and len(toks) < c:
        return sc.error(
            line,
            f"last data line has {len(toks)} of {c} values: the file is truncated",
            "re-export the clip or delete the partial last line",
        )
    return sc.error(
        line,
        f"data line has {len(toks)} values but the hierarchy declares {c} channels per frame",
        "each data line must hold one value per channel",
    )


def _read_data_by_line(
    sc: _Scanner, rest: str, base_line: int, c: int, n_frames: int, notes: list[str]
) -> np.ndarray:
    """Line-by-line read after the one-call parser refused the data.

    Raises at the first bad line within the declared frames. Content after the
    declared frames that is not whole frames (a footer, a partial line) is
    ignored with a warning; whole extra frames are returned, for the caller's
    count warning.

    Returns
    -------
    (R, C) float64
    """
    rows = rest.split("\n")
    filled = [k for k, r in enumerate(rows) if r.strip()]
    frames, end = 0, len(rows)
    for i, k in enumerate(filled):
        toks = rows[k].split()
        err = _bad_row(sc, base_line + k, toks, c, last=i == len(filled) - 1)
        if err is not None:
            if frames < n_frames or c == 0:
                raise err
            notes.append(
                f"{sc.file}: line {base_line + k}: MOTION: data after the {n_frames} frames "
                f"that Frames: declares is not whole frames of numbers; ignored from here"
            )
            end = k
            break
        frames += len(toks) // c
    try:
        return np.array("\n".join(rows[:end]).split(), np.float64).reshape(-1, c)
    except ValueError:  # every token matched _NUMBER, so this is not expected
        raise sc.error(
            base_line, "MOTION data cannot be read as numbers", "check the data lines"
        ) from None


def _read_data(
    sc: _Scanner,
    rest: str,
    base_line: int,
    n_frames: int,
    frames_line: int,
    c: int,
    h: _Hierarchy,
    notes: list[str],
) -> np.ndarray:
    """Parse the MOTION values into ``(n_frames, c)``, checking counts and finiteness."""
    if not rest.strip():
        # Without channels a frame has no values, so only Frames: says how many.
        values = np.zeros((n_frames if c == 0 else 0, c))
        one_per_line = True
    else:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                # One C-level call for the whole clip; comments=None because '#'
                # is not part of BVH and must not hide values.
                arr = np.loadtxt(io.StringIO(rest), dtype=np.float64, comments=None, ndmin=2)
        except ValueError:
            arr = _read_data_by_line(sc, rest, base_line, c, n_frames, notes)
            one_per_line = False
        else:
            k = arr.shape[1]
            if c == 0 or k % c:
                # Every line has k values, so the first data line is already wrong.
                first = next(i for i, r in enumerate(rest.split("\n")) if r.strip())
                raise sc.error(
                    base_line + first,
                    f"data line has {k} values but the hierarchy declares {c} channels per frame",
                    "each data line must hold one value per channel",
                )
            one_per_line = k == c
            arr = arr.reshape(-1, c)
        values = arr
    rows = values.shape[0]
    if rows < n_frames:
        raise sc.error(
            sc.eof_line(),
            f"file ends after {rows} of the {n_frames} frames that Frames: (line {frames_line}) "
            "declares",
            "the file is truncated; re-export it or correct Frames:",
        )
    if rows > n_frames:
        unit = "data lines" if one_per_line else "frames of data"
        notes.append(
            f"{sc.file}: line {frames_line}: MOTION: {rows} {unit} but Frames: {n_frames} "
            f"declares; using the first {n_frames}"
        )
        values = np.ascontiguousarray(values[:n_frames])
    finite = np.isfinite(values)
    if not finite.all():
        r, col = (int(i[0]) for i in np.nonzero(~finite))
        line = int(_data_line_numbers(rest, base_line, c)[r])
        starts = np.cumsum([0] + [len(ch or ()) for ch in h.channels])
        j = int(np.searchsorted(starts, col, side="right") - 1)
        channel = (h.channels[j] or ())[col - starts[j]]
        raise sc.error(
            line,
            f"{values[r, col]} in MOTION data (frame {r}, joint {h.names[j]!r} {channel})",
            "replace NaN/inf values with numbers, e.g. by re-exporting the clip",
        )
    return values


# --------------------------------------------------------------------------- whole file


def _parse(text: str, file: str, notes: list[str], read: ReadOptions = DEFAULT_READ) -> Motion:
    # Universal newlines: '\r\n' and old Mac '\r' both end a line, so that line
    # numbers in messages match what an editor shows.
    if "\r" in text:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    text = text.removeprefix("\ufeff")
    sc = _Scanner(text, file)
    h, _ = _read_hierarchy(sc, notes)
    read.over("joints", len(h.names), "max_joints", file=file, where="HIERARCHY")
    n_frames, frames_line, time_text = _read_motion_header(sc)
    # Before the data is parsed: a frame count costs memory even without data lines.
    read.over("frames", n_frames, "max_frames", file=file, where=f"line {frames_line}")
    channels = tuple(ch or () for ch in h.channels)
    counts = np.array([len(ch) for ch in channels], np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    c = int(counts.sum())
    data = _read_data(sc, text[sc.pos :], sc.line, n_frames, frames_line, c, h, notes)
    skeleton = Skeleton(
        names=tuple(h.names),
        parents=np.asarray(h.parents, np.int64),
        offsets=np.asarray(h.offsets, np.float64).reshape(-1, 3),
        end_site_parents=np.asarray(h.end_parents, np.int64),
        end_site_offsets=np.asarray(h.end_offsets, np.float64).reshape(-1, 3),
    )
    return Motion(
        skeleton=skeleton,
        channels=channels,
        channel_start=starts,
        data=data,
        frame_time=float(time_text),
        frame_time_text=time_text,
        file=file,
        warnings=tuple(notes),
    )
