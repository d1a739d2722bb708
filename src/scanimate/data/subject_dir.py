"""A subject folder: :class:`SubjectDir` is the one place that knows its layout, reads and
writes its ``subject.json`` (:class:`SubjectMeta`), lists its frames and splits, reads and
writes its scans, fits and ground truth, and writes a new subject whole or not at all. ``synth``,
``fit`` and ``refit`` write subjects through it; the loaders
(:class:`scanimate.data.dataset.SubjectDataset`, :class:`scanimate.data.subject.Subject`),
training, evaluation and the demo read them through it.

Layout (CAPE-like)::

    <subject>/subject.json          metadata (:class:`SubjectMeta`); absent in a plain CAPE folder
    <subject>/minimal_body.ply      rest-pose unclothed body of the subject's shape (optional;
                                    or .obj)
    <subject>/frames/<id>.mesh.npz  raw scan in world space, vertex colours, as compact arrays
                                    (scanimate.data.meshio.SCAN_ARRAYS_SUFFIX; what synth and fit
                                    write), or <id>.ply / .obj / .glb / .gltf / .stl
    <subject>/frames/<id>.npz       its body fit: pose (72,) axis-angle radians, transl (3,) in
                                    the scan file's unit, betas (K,) (CAPE's .pkl: opt-in)
    <subject>/gt/<id>.npz           clean posed clothed mesh, world space (optional; or .ply,
                                    .obj); synth's hold only the vertices and name the topology
    <subject>/gt/topology.npz       the faces and colours every gt/<id>.npz shares (rest vertices)
    <subject>/gt/canonical.ply      clean clothed mesh in the canonical pose (optional)
    <subject>/gt/weights.npy        (V, 24) float32 skinning weights of gt/canonical.ply (optional)
    <subject>/gt/rest.ply           the same mesh in the rest pose (optional)
    <subject>/gt/poses.npz          ids (N,), pose (N, 72) true poses, transl (N, 3) (synth)
    <subject>/preview.png           synth --preview: the canonical GT and some scans
    <subject>/fit_report.json       scanimate fit: per-frame residuals, rejected frames, timings
    <subject>/fit_report.html       the same with pictures (fit_overlay.png beside it)
    <subject>/fit_config.yaml       scanimate fit: its solver settings
    <subject>/refit_report.json     scanimate refit: each refined frame's residuals
    <subject>/refit_config.yaml     scanimate refit: its settings

``<id>`` is ``<seq>_<frame:04d>`` (CAPE's ``<seq>.<frame:06d>`` reads too). A folder without
``frames/`` holds its scans and fits itself (a plain CAPE folder; ``minimal_body`` and
``subject`` there are not frames). Without ``subject.json`` every frame is "train".

Names: a compact scan ``<id>.mesh.npz`` and a fit ``<id>.npz`` share the ``.npz`` ending; the one
rule that tells them apart is :func:`scanimate.data.meshio.scan_stem` (a scan is what it names;
every other ``.npz`` / ``.pkl`` is a fit). Fits keep the name ``<id>.npz``, which is what CAPE
and every subject written so far use.

Units: every mesh and translation of a subject is in its ``units`` ("m", "cm", "mm"; "auto":
detect from the scans), the factor to metres :data:`scanimate.data.units.UNITS`; readers
convert to metres (:class:`~scanimate.data.dataset.SubjectDataset`), the raw file readers here
do not. Poses are radians.

Versions: ``subject.json`` carries ``version`` (:data:`SUBJECT_VERSION`); a file without one is
version 0 (written before it existed) and reads the same. ``tests/fixtures/subject_v0`` is
such a subject.
"""

from __future__ import annotations

import contextlib
import json
import math
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from scanimate.config import BODY_MODELS, FIT_CONFIG_FILE, REFIT_CONFIG_FILE
from scanimate.data.meshio import (
    ARRAYS_SUFFIX,
    MESH_SUFFIXES,
    SCAN_ARRAYS_SUFFIX,
    Mesh,
    read_mesh,
    scan_stem,
    write_mesh,
)
from scanimate.data.units import UNITS
from scanimate.errors import InputError
from scanimate.utils.io import atomic_write_json, check_output_dir, staged_directory
from scanimate.utils.layout import LayoutPath

SUBJECT_VERSION = 1
"""The ``subject.json`` version this code writes (0: files without ``version``)."""
META_FILE = "subject.json"
FRAMES_DIR = "frames"
GT_DIR = "gt"
SPLITS = ("train", "interp", "extrap")
DECLARED_UNITS = (*UNITS, "auto")
"""Values of ``subject.json``'s ``units``."""
FIT_SUFFIX = ".npz"
"""The ending of the fits a writer writes (``frames/<id>.npz``)."""
POSE_SUFFIXES = (FIT_SUFFIX, ".pkl")
"""Fit file endings a subject may hold (``.npz`` preferred over CAPE's ``.pkl``)."""
GT_SUFFIXES = (ARRAYS_SUFFIX, *MESH_SUFFIXES)
"""Endings of ``gt/<id>``: compact arrays, or .ply / .obj."""
GT_TOPOLOGY = "topology.npz"
"""In ``gt/``: the faces and colours every frame's clean mesh shares (with the rest vertices)."""
_ID_RE = re.compile(r"^(?P<seq>.+)[_.](?P<index>\d+)$")
_NOT_FRAMES = ("minimal_body", "subject")  # in a folder without frames/


def parse_frame_id(frame_id: str) -> tuple[str, int]:
    """``"walk_0012"`` (or CAPE's ``"walk.000012"``) -> ``("walk", 12)``; else ``(id, 0)``."""
    match = _ID_RE.match(frame_id)
    return (match["seq"], int(match["index"])) if match else (frame_id, 0)


def frame_id(seq: str, index: int) -> str:
    """The id a writer gives frame ``index`` of sequence ``seq``: ``<seq>_<index:04d>``."""
    return f"{seq}_{index:04d}"


def _section(data: Mapping, key: str, path: Path | None) -> dict | None:
    """``data[key]`` when it is a JSON object (None when absent or null)."""
    value = data.get(key)
    if value is not None and not isinstance(value, dict):
        raise InputError(f"'{key}' must be a JSON object", path)
    return value


@dataclass
class SubjectMeta:
    """``subject.json``: what every subject has, and each writer's own record.

    Attributes:
        name: the subject's name (default: its folder's).
        body_model: "anny24", "anny24-small" or "smpl" (default "anny24").
        betas: (K,) shape coefficients, or None (each fit's own betas then).
        units: "m", "cm", "mm" or "auto" (default): the unit of every mesh and translation.
        fps: frames per second of the scans, or None.
        split: split name -> frame ids ("train", "interp", "extrap"; others allowed), or None
            (every frame "train").
        canonical_pose: the pose ``gt/canonical.ply`` is in (``name``, ``hip_degrees``; synth).
        motions: sequence -> {frames, source, role, fps, source_frames} (synth).
        gt: what the ground truth holds (vertex and face counts, file names, and
            ``skinning_weights: false`` for free cloth; synth).
        source: where the scans came from (``kind``, ``scans``; fit).
        fit: the fit's world (``scale``, ``rotation``), detection, report, frames (fit).
        refit: the run, frames and settings of a refit (refit).
        scanimate_version: the package version that wrote the file.
        version: the file's :data:`SUBJECT_VERSION` (0 for a file without one).
        extra: every other key, kept as found (synth's preset, garments, seed, noise, scanner,
            scans and cloth).
    """

    name: str
    body_model: str = "anny24"
    betas: list[float] | None = None
    units: str = "auto"
    fps: float | None = None
    split: dict[str, list[str]] | None = None
    canonical_pose: dict | None = None
    motions: dict[str, dict] = field(default_factory=dict)
    gt: dict | None = None
    source: dict | None = None
    fit: dict | None = None
    refit: dict | None = None
    scanimate_version: str | None = None
    version: int = SUBJECT_VERSION
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def metres_per_unit(self) -> float | None:
        """Metres per unit of the declared ``units`` (:data:`scanimate.data.units.UNITS`),
        None for "auto" (the scans tell)."""
        return UNITS.get(self.units)

    def to_json(self) -> dict[str, Any]:
        """The JSON object of ``subject.json`` (``version`` first; keys of None values left
        out)."""
        out: dict[str, Any] = {"version": self.version}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "extra" or value is None or (f.name == "motions" and not value):
                continue
            out[f.name] = value
        return out | {k: v for k, v in self.extra.items() if k not in out}

    @classmethod
    def from_json(cls, data: Any, path: Path | None = None, name: str = "subject"
                  ) -> SubjectMeta:
        """Check and read a ``subject.json`` object (``path`` names it in errors; ``name`` is
        the default name). Raises a one-line InputError for anything malformed."""
        if not isinstance(data, dict):
            raise InputError("subject.json must hold a JSON object", path)
        version = data.get("version", 0)
        if isinstance(version, bool) or not isinstance(version, int) or version < 0:
            raise InputError(f"'version' must be a whole number >= 0, got {version!r}", path)
        if version > SUBJECT_VERSION:
            raise InputError(f"subject.json version {version} is newer than this scanimate "
                             f"reads ({SUBJECT_VERSION}); update scanimate", path)
        body_model = data.get("body_model", "anny24")
        if body_model not in BODY_MODELS:
            raise InputError(f"unknown body_model {body_model!r}; use {', '.join(BODY_MODELS)}",
                             path)
        units = data.get("units", "auto")
        if units not in DECLARED_UNITS:
            known = ", ".join(repr(u) for u in DECLARED_UNITS)
            raise InputError(f"units must be one of {known}, got {units!r}", path)
        known_keys = {f.name for f in fields(cls)} - {"extra"}
        return cls(
            name=str(data.get("name") or name), body_model=body_model,
            betas=_betas(data.get("betas"), path), units=units, fps=_fps(data.get("fps"), path),
            split=_split(data.get("split"), path),
            canonical_pose=_section(data, "canonical_pose", path),
            motions=_section(data, "motions", path) or {}, gt=_section(data, "gt", path),
            source=_section(data, "source", path), fit=_section(data, "fit", path),
            refit=_section(data, "refit", path),
            scanimate_version=None if data.get("scanimate_version") is None else str(
                data["scanimate_version"]),
            version=version, extra={k: v for k, v in data.items() if k not in known_keys},
        )


def _betas(value: Any, path: Path | None) -> list[float] | None:
    if value is None:
        return None
    ok = isinstance(value, list) and all(
        isinstance(b, (int, float)) and not isinstance(b, bool) and math.isfinite(b)
        for b in value)
    if not ok:
        raise InputError("'betas' must be a list of finite numbers", path)
    return [float(b) for b in value]


def _fps(value: Any, path: Path | None) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0 or (
            not math.isfinite(value)):
        raise InputError(f"'fps' must be a number > 0, got {value!r}", path)
    return float(value)


def _split(value: Any, path: Path | None) -> dict[str, list[str]] | None:
    if value is None:
        return None
    if not isinstance(value, dict):
        raise InputError("'split' must map split names to lists of frame ids", path)
    for name, ids in value.items():
        if not isinstance(ids, list) or not all(isinstance(i, str) for i in ids):
            raise InputError(f"split {name!r} must be a list of frame ids", path)
    return {str(name): list(ids) for name, ids in value.items()}


@dataclass(frozen=True)
class FrameFiles:
    """One frame's files: its scan (any format :func:`read_mesh` takes) and its fit."""

    scan: Path
    fit: Path


@dataclass(frozen=True)
class GroundTruthPoses:
    """``gt/poses.npz``: ``ids`` (N,), ``pose`` (N, 72) float64 true poses (radians),
    ``transl`` (N, 3) float64 in the subject's units."""

    ids: list[str]
    pose: np.ndarray
    transl: np.ndarray

    def rows(self, ids: list[str]) -> list[int]:
        """Row of each of ``ids`` (KeyError for an id without a true pose)."""
        where = {fid: k for k, fid in enumerate(self.ids)}
        return [where[fid] for fid in ids]


class SubjectDir:
    """One subject folder (see the module docstring for its layout).

    Args:
        root: the folder.
        name: the subject's name when it is not the folder's (a subject being written into a
            staging folder, :meth:`create`).
    """

    def __init__(self, root: str | Path, name: str | None = None) -> None:
        self.root = Path(root)
        self.name = name or self.root.resolve().name
        self._meta: SubjectMeta | None = None
        self._files: dict[str, FrameFiles] | None = None

    @classmethod
    def open(cls, root: str | Path) -> SubjectDir:
        """An existing subject folder (InputError when it is missing or not a folder)."""
        root = Path(root)
        if not root.exists():
            raise InputError("subject directory not found", root)
        if not root.is_dir():
            raise InputError("not a directory (expected a subject directory)", root)
        return cls(root)

    @classmethod
    @contextlib.contextmanager
    def create(cls, out: str | Path, force: bool = False) -> Iterator[SubjectDir]:
        """Write a new subject at ``out`` whole or not at all: yields the (empty) subject of a
        staging folder beside ``out``, named as ``out``, that takes ``out``'s place when the
        block ends (:func:`scanimate.utils.io.staged_directory`); an error leaves no partial
        subject and an old one intact. A non-empty ``out`` needs ``force``."""
        out = Path(out)
        check_output_dir(out, force)
        with staged_directory(out) as tmp:
            yield cls(tmp, name=out.resolve().name)

    # -- layout ---------------------------------------------------------------------------

    meta_path = LayoutPath(META_FILE)
    gt_dir = LayoutPath(GT_DIR)
    minimal_body_path = LayoutPath(f"minimal_body{MESH_SUFFIXES[0]}", doc=(
        "Where a writer puts the minimal body (``minimal_body.ply``)."))
    gt_topology_path = LayoutPath(GT_TOPOLOGY, "gt_dir")
    gt_canonical_path = LayoutPath("canonical.ply", "gt_dir")
    gt_weights_path = LayoutPath("weights.npy", "gt_dir")
    gt_rest_path = LayoutPath("rest.ply", "gt_dir")
    gt_poses_path = LayoutPath("poses.npz", "gt_dir")
    preview_path = LayoutPath("preview.png")
    fit_report_path = LayoutPath("fit_report.json")
    fit_report_html_path = LayoutPath("fit_report.html")
    fit_config_path = LayoutPath(FIT_CONFIG_FILE)
    refit_report_path = LayoutPath("refit_report.json")
    refit_config_path = LayoutPath(REFIT_CONFIG_FILE)

    @property
    def frames_dir(self) -> Path:
        """``frames/``, or the folder itself when it has no ``frames/`` but scans of its own
        (a plain CAPE folder)."""
        frames = self.root / FRAMES_DIR
        if frames.is_dir() or not self.root.is_dir():
            return frames
        flat = any(p.is_file() and scan_stem(p) not in (None, *_NOT_FRAMES)
                   for p in self.root.iterdir())
        return self.root if flat else frames

    def relative(self, path: Path) -> str:
        """``path`` (inside the subject) as ``subject.json`` names files: relative, with "/"."""
        return Path(path).relative_to(self.root).as_posix()

    def scan_path(self, frame_id: str) -> Path:
        """Where a writer puts frame ``frame_id``'s scan: ``frames/<id>.mesh.npz``."""
        return self.frames_dir / f"{frame_id}{SCAN_ARRAYS_SUFFIX}"

    def fit_path(self, frame_id: str) -> Path:
        """Where a writer puts frame ``frame_id``'s body fit: ``frames/<id>.npz``."""
        return self.frames_dir / f"{frame_id}{FIT_SUFFIX}"

    def find_minimal_body(self) -> Path | None:
        """The minimal body's file (``.ply`` or ``.obj``), None without one."""
        paths = (self.root / f"minimal_body{suffix}" for suffix in MESH_SUFFIXES)
        return next((path for path in paths if path.is_file()), None)

    def gt_frame_path(self, frame_id: str) -> Path:
        """Where a writer puts frame ``frame_id``'s clean posed mesh: ``gt/<id>.npz``."""
        return self.gt_dir / f"{frame_id}{ARRAYS_SUFFIX}"

    def find_gt_frame(self, frame_id: str) -> Path | None:
        """Frame ``frame_id``'s clean posed mesh (``gt/<id>.npz``, ``.ply`` or ``.obj``), or
        None."""
        paths = (self.gt_dir / f"{frame_id}{suffix}" for suffix in GT_SUFFIXES)
        return next((path for path in paths if path.is_file()), None)

    def gt_frame_files(self) -> list[Path]:
        """Every frame's clean posed mesh in ``gt/`` (``<id>.npz``, ``.ply`` or ``.obj``),
        sorted by name: the shared topology, the true poses and the canonical and rest meshes
        are not frames."""
        if not self.gt_dir.is_dir():
            return []
        others = {self.gt_topology_path, self.gt_poses_path, self.gt_canonical_path,
                  self.gt_rest_path}
        return sorted(p for p in self.gt_dir.iterdir() if p.is_file() and p not in others
                      and not p.name.startswith(".") and p.suffix.lower() in GT_SUFFIXES)

    @classmethod
    def frame_meshes(cls, folder: str | Path) -> list[Path]:
        """The frames' meshes a folder holds, sorted by name (what ``scanimate render`` shows).

        A subject's ``gt/`` (beside its ``subject.json`` or ``frames/``): the clean posed meshes
        (:meth:`gt_frame_files`). Any other folder is read as a subject: the scans of its
        ``frames/``, or of the folder itself (``scanimate animate``'s output, a plain CAPE
        folder), in every format :func:`~scanimate.data.meshio.read_mesh` reads, compact
        ``.mesh.npz`` included; body fits, ``minimal_body`` and other files are left out.
        """
        folder = Path(folder)
        owner = cls(folder.parent)
        if folder.name == GT_DIR and (owner.has_meta() or (owner.root / FRAMES_DIR).is_dir()):
            return owner.gt_frame_files()
        subject = cls(folder)
        frames = subject.frames_dir
        if not frames.is_dir():
            return []
        skip = (None, *_NOT_FRAMES) if frames == subject.root else (None,)
        return sorted(p for p in frames.iterdir() if p.is_file()
                      and not p.name.startswith(".") and scan_stem(p) not in skip)

    # -- subject.json ---------------------------------------------------------------------

    def has_meta(self) -> bool:
        """Whether the folder has a ``subject.json``."""
        return self.meta_path.is_file()

    @property
    def meta(self) -> SubjectMeta:
        """``subject.json`` (read once; defaults without one)."""
        if self._meta is None:
            self._meta = self.read_meta()
        return self._meta

    def read_meta(self, body_model: str | None = None) -> SubjectMeta:
        """Read and check ``subject.json`` (defaults when there is none); ``body_model``
        overrides the file's. One-line InputError naming the file when it is malformed."""
        path, data = self.meta_path, {}
        if path.is_file():
            try:
                data = json.loads(path.read_text(encoding="utf-8"))
            except json.JSONDecodeError as exc:
                where = f"line {exc.lineno} column {exc.colno}"
                raise InputError(f"not valid JSON ({exc.msg} at {where})", path) from exc
            except (OSError, UnicodeDecodeError) as exc:
                raise InputError(f"cannot read subject.json ({exc})", path) from exc
            if not isinstance(data, dict):
                raise InputError("subject.json must hold a JSON object", path)
        if body_model is not None:
            data = data | {"body_model": body_model}
        return SubjectMeta.from_json(data, path, self.name)

    def write_meta(self, meta: SubjectMeta) -> None:
        """Write ``subject.json`` (atomically) as this version's (:data:`SUBJECT_VERSION`)."""
        meta = replace(meta, version=SUBJECT_VERSION)
        atomic_write_json(self.meta_path, meta.to_json())
        self._meta = meta

    # -- frames and splits ----------------------------------------------------------------

    def frame_files(self) -> dict[str, FrameFiles]:
        """Every frame's files, in frame order (sequence, then number). A frame is a scan
        (:func:`~scanimate.data.meshio.scan_stem`) with a fit of the same id (``.npz``, else
        ``.pkl``); an empty dict for a folder with neither.

        Raises:
            InputError: two scans of one frame, a scan without fit or a fit without scan.
        """
        if self._files is not None:
            return self._files
        folder, scans, fits = self.frames_dir, {}, {}
        if not folder.is_dir():
            return {}
        skip = set(_NOT_FRAMES) if folder == self.root else set()
        for path in sorted(folder.iterdir()):
            scan = scan_stem(path)
            suffix, stem = path.suffix.lower(), scan or path.stem
            if stem.startswith(".") or stem in skip or not path.is_file():
                continue
            if scan is not None:
                if stem in scans:
                    raise InputError(f"two scans for frame {stem!r} ({scans[stem].name})", path)
                scans[stem] = path
            elif suffix in POSE_SUFFIXES and (stem not in fits or suffix == FIT_SUFFIX):
                fits[stem] = path  # prefer .npz over .pkl
        for stem, path in scans.items():
            if stem not in fits:
                raise InputError(f"scan has no pose file ({stem}{FIT_SUFFIX})", path)
        for stem, path in fits.items():
            if stem not in scans:
                raise InputError(f"pose file has no scan ({stem}.ply)", path)
        order = sorted(scans, key=lambda i: (*parse_frame_id(i), i))
        self._files = {fid: FrameFiles(scans[fid], fits[fid]) for fid in order}
        return self._files

    def frame_ids(self) -> list[str]:
        """Every frame id, in frame order."""
        return list(self.frame_files())

    def splits(self) -> dict[str, list[str]]:
        """Split name -> frame ids: ``subject.json``'s ``split`` ("train", "interp" and
        "extrap" always present), or every frame "train" without one.

        Raises:
            InputError: a split lists a frame the folder does not hold.
        """
        raw, ids = self.meta.split, self.frame_ids()
        if raw is None:
            return {"train": ids, "interp": [], "extrap": []}
        known = set(ids)
        splits: dict[str, list[str]] = {name: [] for name in SPLITS}
        for name, members in raw.items():
            missing = [i for i in members if i not in known]
            if missing:
                shown = ", ".join(missing[:3]) + (", ..." if len(missing) > 3 else "")
                msg = f"split {name!r} lists {len(missing)} frame(s) that do not exist: {shown}"
                raise InputError(msg, self.meta_path)
            splits[name] = list(members)
        return splits

    def _files_of(self, frame_id: str) -> FrameFiles:
        files = self.frame_files()
        if frame_id not in files:
            raise InputError(f"no frame {frame_id!r}", self.frames_dir)
        return files[frame_id]

    # -- scans, fits and ground truth -----------------------------------------------------

    def read_scan(self, frame_id: str) -> Mesh:
        """Frame ``frame_id``'s raw scan, as in the file (the subject's units, unchecked)."""
        return read_mesh(self._files_of(frame_id).scan)

    def write_scan(self, frame_id: str, mesh: Mesh) -> Path:
        """Write frame ``frame_id``'s scan (:meth:`scan_path`, compact arrays, atomically;
        vertices in the subject's units; ``frames/`` made when missing); returns its path."""
        path = self.scan_path(frame_id)
        write_mesh(path, mesh)
        self._files = None
        return path

    def read_fit(self, frame_id: str, allow_pickle: bool = False
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Frame ``frame_id``'s body fit (:func:`scanimate.data.dataset.read_fit`): pose (72,)
        radians, transl (3,) in the subject's units, betas (K,) (``subject.json``'s when the
        file has none), all float64."""
        from scanimate.data.dataset import read_fit

        return read_fit(self._files_of(frame_id).fit, allow_pickle, self.meta.betas)

    def write_fit(self, frame_id: str, pose: np.ndarray, transl: np.ndarray,
                  betas: np.ndarray) -> Path:
        """Write frame ``frame_id``'s body fit (:func:`scanimate.data.dataset.write_fit`) at
        :meth:`fit_path`: pose (72,) radians, transl (3,) in the subject's units, betas (K,);
        returns its path."""
        from scanimate.data.dataset import write_fit

        path = self.fit_path(frame_id)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_fit(path, pose, transl, betas)
        self._files = None
        return path

    def read_gt_poses(self) -> GroundTruthPoses | None:
        """``gt/poses.npz`` (the true poses synth played), None without it."""
        path = self.gt_poses_path
        if not path.is_file():
            return None
        try:
            with np.load(path, allow_pickle=False) as data:
                ids = [str(i) for i in data["ids"]]
                pose = np.asarray(data["pose"], dtype=np.float64).reshape(len(ids), 72)
                transl = np.asarray(data["transl"], dtype=np.float64).reshape(len(ids), 3)
        except Exception as exc:
            detail = " ".join(str(exc).split())[:120] or type(exc).__name__
            raise InputError(f"corrupt or unreadable ground-truth poses ({detail})",
                             path) from exc
        return GroundTruthPoses(ids, pose, transl)

    # -- loading --------------------------------------------------------------------------

    def dataset(self, split: str | None = None, **kwargs):
        """The frames of ``split`` in metres: a
        :class:`~scanimate.data.dataset.SubjectDataset` (``kwargs`` as it takes)."""
        from scanimate.data.dataset import SubjectDataset

        return SubjectDataset(self.root, split=split, **kwargs)
