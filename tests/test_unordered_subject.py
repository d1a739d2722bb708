"""scripts/unordered_subject.py: a subject's frames renamed as one sequence in a random order,
their fits, splits and ground truth kept with them."""

from __future__ import annotations

import json

import numpy as np

from scanimate.data.motion_history import history_share
from scanimate.data.subject_dir import SubjectDir
from tests.script_module import load_script


def _subject(root):
    frames = root / "frames"
    (root / "gt").mkdir(parents=True)
    frames.mkdir()
    ids = [f"walk_{i:04d}" for i in range(6)]
    for k, fid in enumerate(ids):
        pose = np.zeros(72)
        pose[3:] = 0.3 * k  # every joint turns 0.3 rad a frame: far too fast at 30 fps
        np.savez(frames / f"{fid}.npz", pose=pose, transl=np.zeros(3), betas=np.zeros(10))
        (frames / f"{fid}.ply").write_text("ply\nformat ascii 1.0\nelement vertex 0\nend_header\n")
        (root / "gt" / f"{fid}.ply").write_text(f"{k}")
    np.savez(root / "gt" / "poses.npz", ids=np.array(ids), pose=np.zeros((6, 72)),
             transl=np.arange(18.0).reshape(6, 3))
    meta = {"name": "s", "fps": 2.0, "motions": {"walk": {"fps": 2.0}},
            "split": {"train": ids[:4], "interp": ids[4:5], "extrap": ids[5:]}}
    (root / "subject.json").write_text(json.dumps(meta))
    return root, ids


def test_the_copy_keeps_each_frames_fit_split_and_truth_under_its_new_name(tmp_path):
    script = load_script("unordered_subject")
    root, ids = _subject(tmp_path / "s")
    new = script.unordered_copy(root, tmp_path / "u", seed=3, fps=30.0)
    assert sorted(new) == ids and sorted(new.values()) == [f"pose_{n:04d}" for n in range(6)]
    assert [new[i] for i in ids] != [f"pose_{n:04d}" for n in range(6)]  # not in order
    out = SubjectDir.open(tmp_path / "u")
    assert out.meta.fps == 30.0 and not out.meta.motions
    assert out.splits()["train"] == [new[i] for i in ids[:4]]
    for old, fid in new.items():
        np.testing.assert_array_equal(out.read_fit(fid)[0],
                                      SubjectDir.open(root).read_fit(old)[0])
        assert (tmp_path / "u" / "gt" / f"{fid}.ply").read_text() == str(ids.index(old))
    truth = out.read_gt_poses()
    row = truth.rows([new["walk_0002"]])[0]
    np.testing.assert_array_equal(truth.transl[row], [6.0, 7.0, 8.0])
    # at 2 fps the frames follow on (0.6 rad/s); renamed at 30 fps they do not
    assert history_share(root, (0.6,), 4.0) == (3, 4)
    assert history_share(tmp_path / "u", (0.6,), 4.0) == (0, 4)
