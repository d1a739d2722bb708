"""A subject's frames in metres: :class:`SubjectDataset` reads the scans, body fits, splits and
optional ground truth of a subject folder through :class:`scanimate.data.subject_dir.SubjectDir`
(which describes the layout and ``subject.json``). CAPE's ``trans`` is read as ``transl``;
``.pkl`` fits need ``allow_pickle=True``. Problems are one-line InputErrors.

Units: ``subject.json`` ``units`` is "m", "cm", "mm" or "auto" (also when absent or without
``subject.json``). Scans and fit translations share the scan file's unit and are both scaled
to metres by one factor, by the one policy of :func:`scanimate.data.units.to_metres`. "auto"
detects the unit once, from the first scan, and every frame must agree with it (else a
one-line InputError naming the frame). "m" trusts metres unless a scan's bounding-box
diagonal is over :data:`~scanimate.data.units.MM_DIAGONAL`; that scan is then centimetres or
millimetres as detected (millimetres when detection still says metres). The scans' up axis is
checked once per subject (a warning when it is clearly not +y); nothing is rotated.
"""

from __future__ import annotations

import pickle
import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from scanimate.body.skeleton import NUM_POSE
from scanimate.data.meshio import Mesh, read_mesh
from scanimate.data.subject_dir import SubjectDir, SubjectMeta, parse_frame_id
from scanimate.data.units import UNITS, detect_up_axis, to_metres, up_axis_is_clear
from scanimate.errors import InputError
from scanimate.utils.io import atomic_save_npz

UNIT_NAMES = {"m": "metres", "cm": "centimetres", "mm": "millimetres"}


class DataWarning(UserWarning):
    """Something odd but usable in a subject directory (e.g. millimetre units)."""


@dataclass
class Frame:
    """One scan with its body fit.

    ``id`` is ``<seq>_<frame:04d>`` (sequence name, frame number ``index``); ``scan`` is the
    raw scan in world space, metres; ``pose`` (72,) float64 axis-angle per joint (radians, root
    first); ``transl`` (3,) float64 metres; ``betas`` (K,) float64 (K may be 0: template shape);
    ``gt_path`` the clean posed mesh if any; ``units`` of the scan file as found ("m", or "cm" /
    "mm" when it was converted; scan and transl were both scaled by the same factor).
    """

    id: str
    seq: str
    index: int
    scan: Mesh
    pose: np.ndarray
    transl: np.ndarray
    betas: np.ndarray
    gt_path: Path | None
    scan_path: Path | None = None
    pose_path: Path | None = None
    units: str = "m"


@dataclass
class ScanStats:
    """Per-scan numbers for ``scanimate info``; ``diagonal`` is in metres."""

    id: str
    n_vertices: int
    n_faces: int
    n_holes: int
    units: str
    diagonal: float


# Hook: callables run by SubjectDataset.validate() on every frame (e.g. "scan far from its
# body fit"); each returns warning strings (or None) and may raise InputError.
FRAME_CHECKS: list[Callable[[Frame], Iterable[str] | None]] = []


def register_frame_check(check: Callable[[Frame], Iterable[str] | None]) -> None:
    """Add a per-frame check to :data:`FRAME_CHECKS` (once)."""
    if check not in FRAME_CHECKS:
        FRAME_CHECKS.append(check)


def select_frames(ids: Sequence, max_frames: int | None) -> list[str]:
    """At most ``max_frames`` ids spread evenly over ``ids`` (all of them for None), in the
    order ``ids`` gives them. Which ones are kept is decided on the ids sorted, so two
    subjects that list the same frames in different orders (a synthetic subject by motion, a
    ``scanimate fit`` folder by name) keep the same frames and their figures compare."""
    if max_frames is None or len(ids) <= max_frames:
        return list(ids)
    ordered = sorted(ids)
    picks = np.round(np.linspace(0, len(ids) - 1, max_frames)).astype(int)
    keep = {ordered[i] for i in picks}
    return [fid for fid in ids if fid in keep]


def check_scan(mesh: Mesh, path: Path) -> None:
    """Raise InputError for non-finite, empty or degenerate meshes."""
    if not np.all(np.isfinite(mesh.vertices)):
        raise InputError("vertices contain NaN or inf", path)
    if mesh.n_vertices == 0 or mesh.n_faces == 0:
        raise InputError(f"empty mesh ({mesh.n_vertices} vertices, {mesh.n_faces} faces)", path)
    if mesh.n_vertices < 4:
        raise InputError(f"degenerate mesh (only {mesh.n_vertices} vertices)", path)
    if mesh.face_areas().max() <= 1e-12 * max(mesh.diagonal() ** 2, 1e-300):
        raise InputError("degenerate mesh (every face has zero area)", path)


def _finite_array(data: dict, keys: tuple[str, ...], path: Path) -> np.ndarray | None:
    """The first of ``keys`` in ``data`` as a finite float64 array, None if none is present."""
    for key in keys:
        if key in data and data[key] is not None:
            try:
                arr = np.asarray(data[key], dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise InputError(f"'{key}' is not numeric", path) from exc
            if not np.all(np.isfinite(arr)):
                raise InputError(f"'{key}' contains NaN or inf", path)
            return arr
    return None


def read_fit(path: str | Path, allow_pickle: bool = False,
             default_betas: Iterable[float] | None = None) -> tuple[np.ndarray, ...]:
    """A body fit: ``.npz`` (``.pkl`` with ``allow_pickle``) with ``pose``, ``transl`` (or
    CAPE's ``trans``), optional ``betas`` (else ``default_betas``, else none). Returns pose (72,)
    float64 axis-angle radians, transl (3,) float64 in file units, betas (K,) float64."""
    path = Path(path)
    if path.suffix.lower() == ".pkl":
        if not allow_pickle:
            raise InputError("pose file is a pickle, which can run code; pass --allow-pickle "
                             "(allow_pickle=True) to load it if you trust it", path)
        try:
            with open(path, "rb") as handle:
                data = pickle.load(handle, encoding="latin1")
        except Exception as exc:
            raise InputError(f"unreadable pickle ({type(exc).__name__})", path) from exc
    else:
        try:
            with np.load(path, allow_pickle=False) as archive:
                data = {key: archive[key] for key in archive.files}
        except Exception as exc:
            detail = " ".join(str(exc).split())[:120] or type(exc).__name__
            raise InputError(f"corrupt or unreadable .npz ({detail})", path) from exc
    if not isinstance(data, dict):
        raise InputError("pose file does not hold named arrays", path)
    pose = _finite_array(data, ("pose",), path)
    if pose is None:
        raise InputError("pose file has no 'pose' array", path)
    if pose.shape not in ((NUM_POSE,), (NUM_POSE // 3, 3)):
        raise InputError(f"'pose' has shape {pose.shape}, expected (72,) or (24, 3)", path)
    transl = _finite_array(data, ("transl", "trans"), path)
    if transl is None:
        raise InputError("pose file has no 'transl' (or 'trans') array", path)
    if transl.shape not in ((3,), (1, 3)):
        raise InputError(f"'transl' has shape {transl.shape}, expected (3,)", path)
    betas = _finite_array(data, ("betas",), path)
    if betas is None:
        betas = np.asarray(list(default_betas or []), dtype=np.float64)
    if betas.ndim > 2 or (betas.ndim == 2 and betas.shape[0] != 1):
        raise InputError(f"'betas' has shape {betas.shape}, expected (K,)", path)
    return pose.reshape(NUM_POSE), transl.reshape(3), betas.reshape(-1)


def write_fit(path: str | Path, pose: np.ndarray, transl: np.ndarray,
              betas: np.ndarray) -> None:
    """Write a body fit as :func:`read_fit` reads it: an ``.npz`` (atomically) with ``pose``
    (72,) axis-angle radians, ``transl`` (3,) in the scan file's units and ``betas`` (K,), all
    float64."""
    atomic_save_npz(path, pose=np.asarray(pose, dtype=np.float64).reshape(NUM_POSE),
                    transl=np.asarray(transl, dtype=np.float64).reshape(3),
                    betas=np.asarray(betas, dtype=np.float64).reshape(-1))


class SubjectDataset:
    """Frames of one subject, loaded on demand, in metres.

    Attributes ``dir`` (its :class:`~scanimate.data.subject_dir.SubjectDir`), ``info`` (its
    ``subject.json``, :class:`~scanimate.data.subject_dir.SubjectMeta`, defaults filled in) and
    ``meta`` (the same as a JSON object).

    Args:
        root: the subject directory.
        split: None (all frames), "train", "interp", "extrap" or another split of subject.json.
        allow_pickle: allow ``.pkl`` fits (a pickle can run code: only for trusted files).
        lazy: load frames on access (True) or all up-front (False, kept in memory).
        body_model: override subject.json's body model (default "anny24").

    Raises InputError (one line, naming the file) for a missing directory, bad subject.json,
    unpaired files, unknown or empty split; frame contents are checked when loaded.
    """

    def __init__(self, root: str | Path, split: str | None = None, allow_pickle: bool = False,
                 lazy: bool = True, body_model: str | None = None) -> None:
        self.dir = SubjectDir.open(root)
        self.root = self.dir.root
        self.allow_pickle = allow_pickle
        self.meta_path = self.dir.meta_path
        self.info: SubjectMeta = (self.dir.meta if body_model is None
                                  else self.dir.read_meta(body_model))
        self.meta: dict[str, Any] = self.info.to_json()  # the same as a JSON object
        if self.info.units in ("cm", "mm"):
            unit = self.info.units
            msg = (f"{self.meta_path}: units are {unit!r}; scans and translations are "
                   "converted to metres")
            warnings.warn(msg, DataWarning, stacklevel=2)
        files = self.dir.frame_files()
        self.frames_dir = self.dir.frames_dir
        if not files:
            msg = ("no frames found (expected <id>.ply/.obj/.glb/.stl or <id>.mesh.npz scans "
                   "with <id>.npz fits)")
            raise InputError(msg, self.frames_dir if self.frames_dir.is_dir() else self.root)
        self._scans = {fid: f.scan for fid, f in files.items()}
        self._poses = {fid: f.fit for fid, f in files.items()}
        self.all_ids = list(files)
        self.splits: dict[str, list[str]] = self.dir.splits()
        self.split = split
        if split is None:
            self.ids = list(self.all_ids)
        elif split not in self.splits:
            msg = f"unknown split {split!r}; choose from {', '.join(self.splits)}"
            raise InputError(msg, self._meta_ref())
        else:
            self.ids = list(self.splits[split])
            if not self.ids:
                raise InputError(f"split {split!r} has no frames", self._meta_ref())
        self._stats: dict[str, ScanStats] = {}
        self._probe: tuple[str, str | None] | None = None  # (subject unit, clear up axis)
        self._frames = None if lazy else [self._load(i) for i in self.ids]

    def _meta_ref(self) -> Path:
        return self.meta_path if self.meta_path.is_file() else self.root

    def __len__(self) -> int:
        return len(self.ids)

    def __getitem__(self, item: int | str) -> Frame:
        """The frame at position ``item`` (or with id ``item``), loaded from disk if lazy."""
        if isinstance(item, str):
            if item not in self.ids:
                raise KeyError(item)
            item = self.ids.index(item)
        if not -len(self) <= item < len(self):
            raise IndexError(f"frame index {item} out of range for {len(self)} frames")
        if self._frames is not None:
            return self._frames[item]
        return self._load(self.ids[item])

    def __iter__(self) -> Iterator[Frame]:
        for i in range(len(self)):
            yield self[i]

    def gt_path(self, frame_id: str) -> Path | None:
        """The clean posed mesh of ``frame_id`` (``gt/<id>.npz``, ``.ply`` or ``.obj``), or
        None."""
        return self.dir.find_gt_frame(frame_id)

    @property
    def units(self) -> str:
        """The subject's scan unit: as declared, or (``"auto"``) detected from the first scan;
        ``"m"`` for a subject declared "m" (single scans may still be converted)."""
        return self._subject_probe()[0]

    def _subject_probe(self, frame_id: str | None = None, mesh: Mesh | None = None
                       ) -> tuple[str, str | None]:
        """(unit, up axis or None when unclear) of the subject, from its first scan, once;
        warns (one line) when that scan is clearly not y-up, and when "auto" converts."""
        if self._probe is not None:
            return self._probe
        ref_id = self.all_ids[0]
        path = self._scans[ref_id]
        if mesh is None or frame_id != ref_id:
            mesh = read_mesh(path)
            check_scan(mesh, path)
        up = detect_up_axis(mesh.vertices, mesh.faces)
        up = up if up_axis_is_clear(mesh.vertices, mesh.faces) else None
        declared = self.meta["units"]
        unit = to_metres(mesh, "auto", up)[1] if declared == "auto" else declared
        self._probe = (unit, up)
        name = self.meta["name"]
        if up not in (None, "y"):
            msg = (f"{self.root}: subject {name!r}: scans look {up} up ({path.name}), not y up; "
                   "they are not rotated, so the pipeline may misread them")
            warnings.warn(msg, DataWarning, stacklevel=5)
        if declared == "auto" and unit != "m":
            msg = (f"{self.root}: units detected as {unit!r} ({UNIT_NAMES[unit]}, from "
                   f"{path.name}); scans and translations are converted to metres")
            warnings.warn(msg, DataWarning, stacklevel=5)
        return self._probe

    def _to_metres(self, mesh: Mesh, path: Path, frame_id: str | None = None
                   ) -> tuple[Mesh, str]:
        """``mesh`` in metres and its unit as found (:func:`~scanimate.data.units.to_metres`):
        declared in subject.json, detected for the subject ("auto"; a frame that disagrees is
        an InputError, an extra mesh takes the subject's unit), or detected per mesh when
        declared (or found) "m" but implausibly large. ``frame_id`` marks a frame (else an
        extra)."""
        declared, up = self.meta["units"], None
        if frame_id is not None or declared == "auto":
            subject_unit, up = self._subject_probe(frame_id, mesh)
        asked = subject_unit if declared == "auto" and frame_id is None else declared
        metres, unit = to_metres(mesh, asked, up if asked == "auto" else None)
        if asked == "auto" and unit != subject_unit:
            first = self._scans[self.all_ids[0]].name
            raise InputError(f"frame {frame_id!r} looks like {UNIT_NAMES[unit]} but "
                             f"{first} like {UNIT_NAMES[subject_unit]}: mixed units across "
                             "frames (set subject.json 'units' or convert)", path)
        if asked == "m" and unit != "m":
            msg = (f"{path}: looks like {UNIT_NAMES[unit]} "
                   f"(bounding-box diagonal {mesh.diagonal():.0f})")
            warnings.warn(msg + "; converted to metres", DataWarning, stacklevel=4)
        return metres, unit

    def _load(self, frame_id: str) -> Frame:
        scan_path, pose_path = self._scans[frame_id], self._poses[frame_id]
        pose, transl, betas = read_fit(pose_path, self.allow_pickle, self.meta.get("betas"))
        scan = read_mesh(scan_path)
        check_scan(scan, scan_path)
        scan, units = self._to_metres(scan, scan_path, frame_id)
        transl = transl * UNITS[units]  # the fit's transl is in the scan's unit
        seq, index = parse_frame_id(frame_id)
        frame = Frame(frame_id, seq, index, scan, pose, transl, betas, self.gt_path(frame_id),
                      scan_path, pose_path, units)
        self._stats[frame_id] = ScanStats(
            frame_id, scan.n_vertices, scan.n_faces, scan.boundary_loops(), units, scan.diagonal()
        )
        return frame

    def minimal_body(self) -> Mesh | None:
        """The subject's rest-pose unclothed body (metres), or None if there is none."""
        path = self.dir.find_minimal_body()
        return None if path is None else self._read_extra(path)

    def _read_extra(self, path: Path) -> Mesh:
        mesh = read_mesh(path)
        check_scan(mesh, path)
        return self._to_metres(mesh, path)[0]

    def gt_canonical(self) -> tuple[Mesh, np.ndarray | None] | None:
        """``gt/canonical.ply`` (metres) and ``gt/weights.npy`` (V, 24) float32 skinning
        weights; None without the mesh, weights None without the .npy."""
        path = self.dir.gt_canonical_path
        if not path.is_file():
            return None
        mesh = self._read_extra(path)
        wpath = self.dir.gt_weights_path
        if not wpath.is_file():
            return mesh, None
        try:
            weights = np.load(wpath, allow_pickle=False)
        except Exception as exc:
            raise InputError(f"corrupt or unreadable .npy ({type(exc).__name__})", wpath) from exc
        if not isinstance(weights, np.ndarray) or weights.shape != (mesh.n_vertices, 24):
            shape = getattr(weights, "shape", None)
            raise InputError(f"weights have shape {shape}, expected ({mesh.n_vertices}, 24)", wpath)
        weights = _finite_array({"weights": weights}, ("weights",), wpath)
        return mesh, weights.astype(np.float32)

    def gt_rest(self) -> Mesh | None:
        """``gt/rest.ply`` (metres), the clean clothed mesh in the rest pose that
        ``gt/canonical.ply`` was skinned from (same vertices), or None."""
        path = self.dir.gt_rest_path
        return self._read_extra(path) if path.is_file() else None

    def validate(self, checks: Iterable[Callable[[Frame], Iterable[str] | None]] = ()
                 ) -> list[str]:
        """Load and check every frame (and the optional extras) now; InputError on the first
        problem. Returns one-line warnings (cm / mm scans converted, scans not y-up, frames in
        no split, missing GT).
        ``checks`` are extra per-frame checks (e.g. :func:`scanimate.data.fitcheck.fit_check`).
        """
        checks = [*FRAME_CHECKS, *checks]
        messages: list[str] = []
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            for frame_id in self.ids:
                frame = self._load(frame_id)
                for check in checks:
                    messages.extend(check(frame) or [])
            self.minimal_body()
            self.gt_canonical()
        messages = [str(w.message) for w in caught] + messages
        in_split = {i for ids in self.splits.values() for i in ids}
        orphans = [i for i in self.all_ids if i not in in_split]
        if orphans and self.split is None:
            messages.append(f"{self._meta_ref()}: {len(orphans)} frame(s) are in no split")
        with_gt = [i for i in self.ids if self.gt_path(i) is not None]
        if with_gt and len(with_gt) < len(self.ids):
            n = len(self.ids) - len(with_gt)
            messages.append(f"{self.dir.gt_dir}: {n} frame(s) have no GT mesh")
        return messages

    def scan_stats(self, frame_id: str) -> ScanStats:
        """Vertex / face / hole counts of one scan (loads it if not yet seen)."""
        if frame_id not in self._stats:
            self._load(frame_id)
        return self._stats[frame_id]

    def stats(self) -> list[ScanStats]:
        """:class:`ScanStats` of every frame of this dataset, in order."""
        return [self.scan_stats(i) for i in self.ids]
