"""Loading body models: the shipped open ``anny24`` asset, or a user's SMPL file via ``smplx``."""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

import numpy as np

from scanimate.body.model import BodyModel
from scanimate.body.skeleton import NUM_JOINTS, PARENTS
from scanimate.config import BODY_MODELS
from scanimate.errors import InputError

ASSET_DIR = Path(__file__).parent / "assets"
ANNY24_FILES = {"full": "anny24.npz", "small": "anny24_small.npz"}


@lru_cache(maxsize=4)
def _load_anny24_cached(variant: str) -> BodyModel:
    path = ASSET_DIR / ANNY24_FILES[variant]
    with np.load(path) as data:
        v = data["v_template"].shape[0]
        reg = np.zeros((NUM_JOINTS, v), dtype=np.float64)
        reg[data["J_regressor_rows"].astype(np.int64), data["J_regressor_cols"]] = data[
            "J_regressor_vals"
        ]
        return BodyModel(
            name="anny24" if variant == "full" else "anny24-small",
            v_template=data["v_template"].astype(np.float32),
            faces=data["faces"].astype(np.int64),
            shapedirs=data["shapedirs"].astype(np.float32),
            J_regressor=reg.astype(np.float32),
            weights=data["weights"].astype(np.float32),
            posedirs=None,
            parents=PARENTS.copy(),
            info=json.loads(str(data["info"])),
        )


def load_anny24(variant: str = "full") -> BodyModel:
    """The open body model shipped with scanimate.

    Args:
        variant: "full" (Anny's watertight 13,348-vertex topology) or "small" (Anny's reduced
            1-2k vertex topology, for fast tests). Both share the same shape coefficients.
    """
    if variant not in ANNY24_FILES:
        raise ValueError(f"unknown anny24 variant {variant!r}; choose from {list(ANNY24_FILES)}")
    return _load_anny24_cached(variant)


def load_smpl(path: str | Path, allow_pickle: bool = False) -> BodyModel:
    """A user-supplied SMPL model file, read through the ``smplx`` package.

    Args:
        path: an ``.npz`` with SMPL's keys (v_template, shapedirs, posedirs, J_regressor, weights,
            kintree_table, f), or an official ``.pkl`` when ``allow_pickle`` is set (a pickle can
            run code: only load files you trust).
        allow_pickle: opt-in for ``.pkl`` model files.

    Raises:
        InputError: missing or unreadable file, pickle without the opt-in, wrong joint count.
    """
    import smplx
    from smplx.utils import Struct

    path = Path(path)
    if not path.is_file():
        raise InputError("SMPL model file not found", path)
    suffix = path.suffix.lower()
    try:
        if suffix == ".npz":
            with np.load(path, allow_pickle=False) as data:
                struct = Struct(**{k: data[k] for k in data.files})
            model = smplx.SMPL(str(path.parent), data_struct=struct, create_transl=False)
        elif suffix == ".pkl":
            if not allow_pickle:
                raise InputError(
                    "is a pickle; pass --allow-pickle (only for files you trust) or convert it "
                    "to .npz", path)
            model = smplx.SMPL(str(path), create_transl=False)
        else:
            raise InputError("SMPL model must be .npz (or .pkl with --allow-pickle)", path)
    except InputError:
        raise
    except Exception as exc:  # smplx/numpy raise many kinds on a bad file
        raise InputError(f"cannot read SMPL model ({type(exc).__name__}: {exc})", path) from exc
    v_template = model.v_template.detach().cpu().numpy()
    num_v = v_template.shape[0]
    parents = model.parents.detach().cpu().numpy().astype(np.int64)
    if len(parents) != NUM_JOINTS:
        raise InputError(f"SMPL model has {len(parents)} joints, expected {NUM_JOINTS}", path)
    parents[0] = -1
    posedirs = model.posedirs.detach().cpu().numpy().T.reshape(num_v, 3, -1)
    return BodyModel(
        name="smpl",
        v_template=v_template.astype(np.float32),
        faces=np.asarray(model.faces, dtype=np.int64),
        shapedirs=model.shapedirs.detach().cpu().numpy().astype(np.float32),
        J_regressor=model.J_regressor.detach().cpu().numpy().astype(np.float32),
        weights=model.lbs_weights.detach().cpu().numpy().astype(np.float32),
        posedirs=posedirs.astype(np.float32),
        parents=parents,
        info={"source": str(path.name)},
    )


def load_body_model(name: str = "anny24", path: str | Path | None = None,
                    allow_pickle: bool = False) -> BodyModel:
    """A body model by name: "anny24", "anny24-small", or "smpl" (needs ``path``)."""
    if name == "anny24":
        return load_anny24("full")
    if name == "anny24-small":
        return load_anny24("small")
    if name == "smpl":
        if path is None:
            raise InputError("body model 'smpl' needs the path of your SMPL model file")
        return load_smpl(path, allow_pickle=allow_pickle)
    raise InputError(f"unknown body model {name!r}; choose from {', '.join(BODY_MODELS)}")
