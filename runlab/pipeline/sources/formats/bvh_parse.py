"""BVH text to a joint table and a frame matrix, with no assumptions about the skeleton.

HIERARCHY is read as tokens, so one-line and multi-line layouts both parse; every joint may have
any channel count and order, and ``End Site`` blocks become channel-less leaf joints named
``<parent>_end``. MOTION must hold ``Frames:``, ``Frame Time:`` and one line of numbers per frame.
Errors name the file and the line.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from runlab.pipeline.errors import MotionFileError

CHANNELS = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
_CANONICAL = {c.lower(): c for c in CHANNELS}
_FRAMES = re.compile(r"^Frames\s*:\s*(\S+)\s*$", re.IGNORECASE)
_FRAME_TIME = re.compile(r"^Frame\s+Time\s*:\s*(\S+)\s*$", re.IGNORECASE)


@dataclass(frozen=True)
class BvhJoint:
    name: str
    parent: int  # index into BvhFile.joints; -1 for the root
    offset: np.ndarray  # (3,) in file units, in the parent's frame
    channels: tuple[str, ...]  # canonical names, file order
    first_column: int  # column of channels[0] in a frame row
    end_site: bool


@dataclass(frozen=True)
class BvhFile:
    path: Path
    joints: tuple[BvhJoint, ...]  # parents before children
    frame_time: float
    frames: np.ndarray  # (N, total channels), file units and degrees

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)


class _Tokens:
    def __init__(self, path: Path, lines: list[str]):
        self.path = path
        self.items = [(tok, n + 1) for n, line in enumerate(lines) for tok in line.split()]
        self.i = 0
        self.last_line = len(lines)

    def fail(self, line: int, problem: str) -> MotionFileError:
        return MotionFileError(self.path, None, f"line {line}: {problem}")

    def peek(self) -> tuple[str, int] | None:
        return self.items[self.i] if self.i < len(self.items) else None

    def take(self, what: str) -> tuple[str, int]:
        item = self.peek()
        if item is None:
            raise self.fail(self.last_line, f"hierarchy ends early: expected {what}")
        self.i += 1
        return item

    def expect(self, word: str) -> int:
        tok, line = self.take(repr(word))
        if tok != word:
            raise self.fail(line, f"expected {word!r}, found {tok!r}")
        return line

    def number(self, what: str) -> float:
        tok, line = self.take(what)
        try:
            value = float(tok)
        except ValueError:
            raise self.fail(line, f"{what}: {tok!r} is not a number") from None
        if not np.isfinite(value):
            raise self.fail(line, f"{what}: {tok!r} is not finite")
        return value


@dataclass
class _Draft:
    """A joint while its block is being read."""

    name: str
    parent: int
    end_site: bool
    offset: list[float] | None = None
    channels: tuple[str, ...] | None = None
    first_column: int = 0
    has_children: bool = False

    def done(self) -> BvhJoint:
        offset = np.array(self.offset if self.offset is not None else [0.0, 0.0, 0.0])
        return BvhJoint(self.name, self.parent, offset, self.channels or (), self.first_column,
                        self.end_site)  # fmt: skip


class _HierarchyParser:
    """Recursive descent over the tokens; channel columns are numbered in file (pre-)order."""

    def __init__(self, tokens: _Tokens):
        self.t = tokens
        self.drafts: list[_Draft] = []
        self.columns = 0

    def joint(self, name: str, parent: int, line: int, end_site: bool) -> None:
        if any(d.name == name for d in self.drafts):
            raise self.t.fail(line, f"joint name {name!r} is used twice")
        self.t.expect("{")
        draft = _Draft(name, parent, end_site)
        index = len(self.drafts)
        self.drafts.append(draft)
        kind = "End Site of" if end_site else "joint"
        while True:
            tok, tline = self.t.take("'}'")
            if tok == "}":
                break
            if tok == "OFFSET":
                if draft.offset is not None:
                    raise self.t.fail(tline, f"{kind} {name!r} has two OFFSETs")
                draft.offset = [self.t.number(f"OFFSET of {name!r}") for _ in range(3)]
            elif tok == "CHANNELS" and not end_site:
                if draft.channels is not None or draft.has_children:
                    raise self.t.fail(tline, f"CHANNELS of {name!r} must come once, before its "
                                      "child joints")  # fmt: skip
                draft.channels = self.channels(name, tline)
                draft.first_column = self.columns
                self.columns += len(draft.channels)
            elif tok in ("JOINT", "End") and not end_site:
                draft.has_children = True
                self.child(tok, index, tline)
            else:
                raise self.t.fail(tline, f"unexpected {tok!r} in {kind} {name!r}")
        if draft.offset is None:
            raise self.t.fail(line, f"{kind} {name!r} has no OFFSET")

    def channels(self, name: str, line: int) -> tuple[str, ...]:
        count = self.t.number(f"CHANNELS count of {name!r}")
        if count != int(count) or not 0 <= count <= 6:
            raise self.t.fail(line, f"CHANNELS count of {name!r} must be 0..6, got {count}")
        names: list[str] = []
        for _ in range(int(count)):
            tok, tline = self.t.take(f"a channel name of {name!r}")
            canonical = _CANONICAL.get(tok.lower())
            if canonical is None:
                raise self.t.fail(tline, f"joint {name!r}: unknown channel {tok!r} (CHANNELS says "
                                  f"{int(count)}; known: {', '.join(CHANNELS)})")  # fmt: skip
            if canonical in names:
                raise self.t.fail(tline, f"joint {name!r}: channel {canonical} appears twice")
            names.append(canonical)
        return tuple(names)

    def child(self, tok: str, parent: int, line: int) -> None:
        if tok == "End":
            self.t.expect("Site")
            self.joint(f"{self.drafts[parent].name}_end", parent, line, end_site=True)
        else:
            name, nline = self.t.take("a joint name")
            self.joint(name, parent, nline, end_site=False)

    def joints(self) -> list[BvhJoint]:
        return [d.done() for d in self.drafts]


def _hierarchy(path: Path, lines: list[str]) -> list[BvhJoint]:
    tokens = _Tokens(path, lines)
    first = tokens.peek()
    if first is None or first[0] != "HIERARCHY":
        raise MotionFileError(path, None, "not a BVH file: it does not start with HIERARCHY")
    tokens.take("HIERARCHY")
    tok, line = tokens.take("ROOT")
    if tok != "ROOT":
        raise tokens.fail(line, f"expected ROOT, found {tok!r}")
    parser = _HierarchyParser(tokens)
    name, nline = tokens.take("the root joint's name")
    parser.joint(name, -1, nline, end_site=False)
    extra = tokens.peek()
    if extra is not None:
        what = (
            "a second ROOT (one skeleton per file is supported)"
            if extra[0] == "ROOT"
            else repr(extra[0])
        )
        raise tokens.fail(extra[1], f"unexpected {what} after the root joint's closing brace")
    return parser.joints()


def _motion(path: Path, lines: list[str], start: int, n_channels: int) -> tuple[float, np.ndarray]:
    """Frame Time and the frame matrix; ``start`` is the 0-based index of the MOTION line."""
    body = [(n + 1, line.strip()) for n, line in enumerate(lines) if n > start and line.strip()]

    def header(k: int, pattern: re.Pattern[str], what: str) -> tuple[str, int]:
        line_no = body[k][0] if k < len(body) else start + 1
        match = pattern.match(body[k][1]) if k < len(body) else None
        if match is None:
            raise MotionFileError(
                path, None, f"line {line_no}: expected '{what}: <value>' after MOTION"
            )
        return match.group(1), line_no

    count_text, count_line = header(0, _FRAMES, "Frames")
    time_text, time_line = header(1, _FRAME_TIME, "Frame Time")
    try:
        n_frames = int(count_text)
    except ValueError:
        raise MotionFileError(
            path, None, f"line {count_line}: Frames {count_text!r} is not a whole number"
        ) from None
    try:
        frame_time = float(time_text)
    except ValueError:
        raise MotionFileError(
            path, None, f"line {time_line}: Frame Time {time_text!r} is not a number"
        ) from None
    if not (np.isfinite(frame_time) and frame_time > 0):
        raise MotionFileError(
            path, None, f"line {time_line}: Frame Time must be positive, got {frame_time}"
        )
    rows = body[2:]
    if len(rows) != n_frames:
        raise MotionFileError(
            path,
            None,
            f"line {count_line}: Frames says {n_frames}, the file has {len(rows)} frame lines",
        )
    frames = np.empty((n_frames, n_channels))
    for k, (line_no, text) in enumerate(rows):
        parts = text.split()
        if len(parts) != n_channels:
            raise MotionFileError(
                path, None, f"line {line_no}: frame {k} has {len(parts)} values, the hierarchy "
                f"declares {n_channels} channels",
            )  # fmt: skip
        try:
            frames[k] = np.array(parts, dtype=np.float64)
        except ValueError:
            bad = next(p for p in parts if not _is_number(p))
            raise MotionFileError(path, None, f"line {line_no}: {bad!r} is not a number") from None
        if not np.isfinite(frames[k]).all():
            raise MotionFileError(
                path, None, f"line {line_no}: frame {k} has a value that is not finite"
            )
    return frame_time, frames


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def parse_bvh(path: str | Path) -> BvhFile:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="strict")
    except FileNotFoundError:
        raise MotionFileError(path, None, "file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MotionFileError(path, None, f"not a readable text file ({exc})") from exc
    lines = text.lstrip("\ufeff").splitlines()
    motion_at = next((n for n, line in enumerate(lines) if line.split()[:1] == ["MOTION"]), None)
    if motion_at is None:
        raise MotionFileError(path, None, "no MOTION section")
    joints = _hierarchy(path, lines[:motion_at])
    n_channels = sum(len(j.channels) for j in joints)
    frame_time, frames = _motion(path, lines, motion_at, n_channels)
    if len(frames) == 0:
        raise MotionFileError(path, None, "has no frames (Frames: 0)")
    return BvhFile(path, tuple(joints), frame_time, frames)


def looks_like_bvh(path: str | Path) -> bool:
    try:
        with Path(path).open(encoding="utf-8") as f:
            return f.read(64).lstrip("\ufeff").lstrip().startswith("HIERARCHY")
    except (OSError, UnicodeDecodeError):
        return False
