"""A small BVH (Biovision hierarchy) reader; its forward kinematics are those of
:func:`scanimate.body.lbs_numpy.forward_kinematics_offsets`.

Supported: one ``ROOT`` hierarchy of ``JOINT`` and ``End Site`` blocks with ``OFFSET`` and
``CHANNELS`` (any order and any subset of ``Xposition Yposition Zposition Xrotation Yrotation
Zrotation``), then ``MOTION`` with ``Frames:`` and ``Frame Time:`` and one line of values per
frame. A ``Frames:`` count within :data:`FRAME_COUNT_SLACK` of the number of data lines is a
warning and the lines present are used; a larger difference is an error. Rotation channels are
Euler angles in degrees composed in the order they are listed (intrinsic, as BVH uses):
channels ``c1 c2 c3`` give ``R = R_c1 @ R_c2 @ R_c3``. A joint's local translation is its
``OFFSET`` plus its position channels (zero when it has none).

Kinematics (rotations act on column vectors): ``W_j = W_parent @ R_j`` and
``P_j = P_parent + W_parent @ T_j``, the root taking ``W_root = R_root`` and ``P_root = T_root``.
At the rest pose (all channels zero) every world rotation is the identity.

Every problem with the text raises :class:`scanimate.errors.InputError` with a one-line message.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from scanimate.body.lbs_numpy import forward_kinematics_offsets
from scanimate.errors import InputError

POSITION_CHANNELS = {"xposition": 0, "yposition": 1, "zposition": 2}
ROTATION_CHANNELS = {"xrotation": 0, "yrotation": 1, "zrotation": 2}
# a 'Frames:' count this close to the number of data lines is a warning (files in the wild
# declare one frame less than they hold); the lines present are used
FRAME_COUNT_SLACK = 2


@dataclass
class BVHData:
    """A parsed BVH file.

    Attributes:
        names: (J,) joint names in file order (parents precede children).
        parents: (J,) int64 parent index per joint, -1 for the root.
        offsets: (J, 3) float64 rest offset of each joint from its parent, file units.
        channels: per joint, its channel names as written (e.g. ``("Zrotation", ...)``).
        end_sites: joint index -> (3,) offset of its ``End Site``, file units.
        rotations: (F, J, 3, 3) float64 local rotation of each joint per frame.
        translations: (F, J, 3) float64 local translation per frame (offset + position channels).
        frame_time: seconds per frame.
    """

    names: list[str]
    parents: np.ndarray
    offsets: np.ndarray
    channels: list[tuple[str, ...]]
    end_sites: dict[int, np.ndarray] = field(default_factory=dict)
    rotations: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 3, 3)))
    translations: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 3)))
    frame_time: float = 1.0 / 30.0

    @property
    def num_frames(self) -> int:
        return int(self.rotations.shape[0])

    @property
    def num_joints(self) -> int:
        return len(self.names)

    @property
    def fps(self) -> float:
        """Frames per second, ``1 / frame_time``."""
        return 1.0 / self.frame_time

    @property
    def root_positions(self) -> np.ndarray:
        """(F, 3) root position per frame, file units."""
        return self.translations[:, 0]

    def index(self, name: str) -> int:
        """Index of the joint called ``name`` (ValueError when absent)."""
        return self.names.index(name)


# ----------------------------------------------------------------------------- rotations
def axis_rotations(axis: int, degrees: np.ndarray) -> np.ndarray:
    """Right-handed rotations about a coordinate axis.

    Args:
        axis: 0, 1 or 2 for x, y, z.
        degrees: (F,) angles in degrees.

    Returns:
        (F, 3, 3) rotation matrices.
    """
    rad = np.deg2rad(np.asarray(degrees, dtype=np.float64))
    c, s = np.cos(rad), np.sin(rad)
    out = np.zeros(rad.shape + (3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    out[..., axis, axis] = 1.0
    out[..., i, i] = c
    out[..., j, j] = c
    out[..., i, j] = -s
    out[..., j, i] = s
    return out


def euler_to_matrices(orders: list[int], degrees: np.ndarray) -> np.ndarray:
    """Compose elementary rotations in listed order: ``R = R_o1 @ R_o2 @ ...``.

    Args:
        orders: axis per rotation channel (0/1/2 for x/y/z), as listed in the file.
        degrees: (F, len(orders)) angles in degrees.

    Returns:
        (F, 3, 3).
    """
    out = np.broadcast_to(np.eye(3), (degrees.shape[0], 3, 3)).copy()
    for k, axis in enumerate(orders):
        out = out @ axis_rotations(axis, degrees[:, k])
    return out


def rest_positions(bvh: BVHData) -> np.ndarray:
    """(J, 3) world joint positions at the rest pose (all channels zero), file units."""
    eye = np.broadcast_to(np.eye(3), (1, bvh.num_joints, 3, 3))
    return forward_kinematics_offsets(eye, bvh.offsets[None], bvh.parents)[1][0]


def world_pose(bvh: BVHData) -> tuple[np.ndarray, np.ndarray]:
    """(F, J, 3, 3) world rotations and (F, J, 3) world positions of every frame, file units
    (:func:`scanimate.body.lbs_numpy.forward_kinematics_offsets`)."""
    return forward_kinematics_offsets(bvh.rotations, bvh.translations, bvh.parents)


# ------------------------------------------------------------------------------- parsing
class _Tokens:
    """Whitespace tokens of the hierarchy, each with its line number."""

    def __init__(self, lines: list[str], source: str | None):
        self.items = [(tok, n + 1) for n, line in enumerate(lines) for tok in _split(line)]
        self.pos = 0
        self.source = source

    def error(self, message: str) -> InputError:
        line = self.items[min(self.pos, len(self.items) - 1)][1] if self.items else 1
        return InputError(f"malformed BVH hierarchy near line {line}: {message}", self.source)

    def next(self, what: str) -> str:
        if self.pos >= len(self.items):
            raise self.error(f"file ends where {what} was expected")
        tok = self.items[self.pos][0]
        self.pos += 1
        return tok

    def expect(self, word: str) -> None:
        tok = self.next(repr(word))
        if tok.upper() != word.upper():
            raise self.error(f"expected {word!r}, found {tok[:40]!r}")

    def number(self, what: str) -> float:
        tok = self.next(what)
        try:
            value = float(tok)
        except ValueError:
            raise self.error(f"bad number {tok[:40]!r} for {what}") from None
        if not np.isfinite(value):
            raise self.error(f"non-finite {what}")
        return value

    def rest_of_line(self) -> str:
        """The remaining tokens on the current token's line, joined by spaces (a joint name)."""
        if self.pos >= len(self.items):
            raise self.error("file ends where a joint name was expected")
        line = self.items[self.pos][1]
        words = []
        while self.pos < len(self.items) and self.items[self.pos][1] == line:
            if self.items[self.pos][0] == "{":
                break
            words.append(self.items[self.pos][0])
            self.pos += 1
        return " ".join(words)


def _split(line: str) -> list[str]:
    return line.replace("{", " { ").replace("}", " } ").split()


def _parse_joint(tok: _Tokens, parent: int, out: dict) -> None:
    """Parse one ``ROOT``/``JOINT`` body (after the keyword) recursively into ``out``."""
    name = tok.rest_of_line()
    if not name:
        raise tok.error("joint without a name")
    if name in out["names"]:
        raise tok.error(f"duplicate joint name {name[:40]!r}")
    index = len(out["names"])
    out["names"].append(name)
    out["parents"].append(parent)
    tok.expect("{")
    tok.expect("OFFSET")
    out["offsets"].append([tok.number("OFFSET") for _ in range(3)])
    tok.expect("CHANNELS")
    count = tok.number("channel count")
    if count != int(count) or not 0 <= count <= 6:
        raise tok.error(f"channel count must be 0..6, got {count:g}")
    names = tuple(tok.next("channel name") for _ in range(int(count)))
    for ch in names:
        if ch.lower() not in POSITION_CHANNELS and ch.lower() not in ROTATION_CHANNELS:
            raise tok.error(f"unknown channel {ch[:40]!r}")
    out["channels"].append(names)
    while True:
        word = tok.next("JOINT, End Site or '}'")
        if word == "}":
            return
        if word.upper() == "JOINT":
            _parse_joint(tok, index, out)
        elif word.upper() == "END":
            tok.expect("Site")
            tok.expect("{")
            tok.expect("OFFSET")
            out["end_sites"][index] = np.array([tok.number("End Site OFFSET") for _ in range(3)])
            tok.expect("}")
        else:
            raise tok.error(f"unexpected {word[:40]!r}")


def _parse_hierarchy(lines: list[str], source: str | None) -> dict:
    tok = _Tokens(lines, source)
    tok.expect("HIERARCHY")
    tok.expect("ROOT")
    out: dict = {"names": [], "parents": [], "offsets": [], "channels": [], "end_sites": {}}
    _parse_joint(tok, -1, out)
    if tok.pos != len(tok.items):
        word = tok.items[tok.pos][0]
        if word.upper() == "ROOT":
            raise tok.error("several ROOT hierarchies are not supported")
        raise tok.error(f"unexpected {word[:40]!r} after the hierarchy")
    return out


def _header_value(line: str, key: str, source: str | None) -> float:
    head, _, value = line.partition(":")
    if " ".join(head.split()).lower() != key.lower():
        raise InputError(f"malformed BVH MOTION header: expected '{key}:'", source)
    try:
        number = float(value)
    except ValueError:
        raise InputError(f"malformed BVH MOTION header: bad '{key}' value", source) from None
    if not np.isfinite(number):
        raise InputError(f"malformed BVH MOTION header: non-finite '{key}'", source)
    return number


def _parse_frames(
    lines: list[str], num_values: int, source: str | None
) -> tuple[np.ndarray, float]:
    """Parse the lines after ``MOTION`` into (F, num_values) values and the frame time."""
    body = [line for line in lines if line.strip()]
    if len(body) < 2:
        raise InputError("truncated BVH: MOTION needs 'Frames:' and 'Frame Time:'", source)
    frames = _header_value(body[0], "Frames", source)
    frame_time = _header_value(body[1], "Frame Time", source)
    if frames != int(frames) or frames < 0:
        raise InputError(f"BVH 'Frames' must be a whole number >= 0, got {frames:g}", source)
    if frame_time <= 0:
        raise InputError(f"BVH 'Frame Time' must be > 0, got {frame_time:g}", source)
    rows = body[2:]
    if len(rows) != int(frames):
        kind = "truncated" if len(rows) < frames else "malformed"
        message = f"'Frames: {int(frames)}' but {len(rows)} frame lines"
        if abs(len(rows) - int(frames)) > FRAME_COUNT_SLACK:
            raise InputError(f"{kind} BVH: {message}", source)
        warnings.warn(f"{source or 'BVH'}: {message}; using the {len(rows)} lines present",
                      stacklevel=4)
    for n, row in enumerate(rows):
        count = len(row.split())
        if count != num_values:
            raise InputError(
                f"BVH frame {n} has {count} values, the hierarchy needs {num_values}", source)
    try:
        values = np.array(" ".join(rows).split(), dtype=np.float64)
    except ValueError:
        raise InputError("BVH motion has a value that is not a number", source) from None
    if not np.all(np.isfinite(values)):
        raise InputError("BVH motion has NaN or infinite values", source)
    return values.reshape(len(rows), num_values), frame_time


def _channel_arrays(
    channels: list[tuple[str, ...]], offsets: np.ndarray, values: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame local rotations (F, J, 3, 3) and translations (F, J, 3) from channel values."""
    frames = values.shape[0]
    rotations = np.empty((frames, len(channels), 3, 3))
    translations = np.broadcast_to(offsets, (frames,) + offsets.shape).copy()
    col = 0
    for j, names in enumerate(channels):
        rot_cols, rot_axes = [], []
        for name in names:
            key = name.lower()
            if key in POSITION_CHANNELS:
                translations[:, j, POSITION_CHANNELS[key]] += values[:, col]
            else:
                rot_cols.append(col)
                rot_axes.append(ROTATION_CHANNELS[key])
            col += 1
        rotations[:, j] = euler_to_matrices(rot_axes, values[:, rot_cols])
    return rotations, translations


def parse_bvh(text: str, source: str | Path | None = None) -> BVHData:
    """Parse BVH text.

    Args:
        text: the whole file.
        source: the file's path, named in error messages.

    Raises:
        InputError: malformed hierarchy, bad numbers, wrong value counts, truncated motion.
    """
    src = None if source is None else str(source)
    lines = text.splitlines()
    motion_at = next((n for n, line in enumerate(lines) if line.strip().upper() == "MOTION"), None)
    if motion_at is None:
        raise InputError("not a BVH file, or truncated: no MOTION section", src)
    hier = _parse_hierarchy(lines[:motion_at], src)
    offsets = np.array(hier["offsets"], dtype=np.float64).reshape(-1, 3)
    num_values = sum(len(c) for c in hier["channels"])
    values, frame_time = _parse_frames(lines[motion_at + 1 :], num_values, src)
    rotations, translations = _channel_arrays(hier["channels"], offsets, values)
    return BVHData(
        names=hier["names"],
        parents=np.array(hier["parents"], dtype=np.int64),
        offsets=offsets,
        channels=hier["channels"],
        end_sites=hier["end_sites"],
        rotations=rotations,
        translations=translations,
        frame_time=float(frame_time),
    )


def read_bvh(path: str | Path) -> BVHData:
    """Read and parse a ``.bvh`` file (InputError when missing, unreadable or malformed)."""
    path = Path(path)
    if not path.is_file():
        raise InputError("BVH file not found", path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise InputError(f"cannot read BVH file ({exc.strerror or exc})", path) from exc
    return parse_bvh(text, path)
