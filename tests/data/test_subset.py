"""scanimate.data.subset: training subsets spread evenly over the sequences, the subject folder
that lists only them, and the data-size table ``scanimate info`` warns from."""

from __future__ import annotations

import json
import warnings

import pytest

from scanimate import cli
from scanimate.data import subset as S
from scanimate.data.dataset import DataWarning, SubjectDataset
from scanimate.data.subject_dir import SubjectDir
from scanimate.errors import InputError


def sequences(**lengths: int) -> dict[str, list[str]]:
    return {seq: [f"{seq}_{i:04d}" for i in range(n)] for seq, n in lengths.items()}


def indices(ids: list[str], seq: str) -> list[int]:
    return [int(i.rsplit("_", 1)[1]) for i in ids if i.startswith(f"{seq}_")]


def test_ids_by_sequence_groups_in_order():
    ids = ["walk_0000", "walk_0002", "arms_0001", "walk.000004"]
    assert S.ids_by_sequence(ids) == {"walk": ["walk_0000", "walk_0002", "walk.000004"],
                                      "arms": ["arms_0001"]}


def test_subset_even_over_sequences():
    seqs = sequences(walk=20, squat=20, arms=20)
    picked = S.select_training_subset(seqs, 6)
    assert len(picked) == 6 and len(set(picked)) == 6
    for seq in seqs:  # two per sequence, at the centres of its halves
        assert indices(picked, seq) == [5, 15]
    # shares follow the lengths, and every sequence keeps one
    picked = S.select_training_subset(sequences(a=30, b=10, c=2), 8)
    assert [len(indices(picked, s)) for s in "abc"] == [5, 2, 1]
    # strata: the picks of a sequence are spread over all of it, not bunched
    picked = S.select_training_subset(sequences(walk=40), 4)
    assert indices(picked, "walk") == [5, 15, 25, 35]


def test_subset_fewer_frames_than_sequences():
    seqs = sequences(a=5, b=5, c=5, d=5, e=5)
    picked = S.select_training_subset(seqs, 2)
    assert [i.split("_")[0] for i in picked] == ["a", "e"]  # the first and the last


def test_subset_deterministic_and_draws_differ():
    seqs = sequences(walk=25, squat=25, arms=25)
    first = S.select_training_subset(seqs, 8)
    assert first == S.select_training_subset(seqs, 8)
    other = S.select_training_subset(seqs, 8, seed=3)
    assert other == S.select_training_subset(seqs, 8, seed=3)
    assert other != first and len(other) == 8
    assert [len(indices(other, s)) for s in seqs] == [len(indices(first, s)) for s in seqs]


def test_subset_all():
    seqs = sequences(walk=3, arms=2)
    every = ["walk_0000", "walk_0001", "walk_0002", "arms_0000", "arms_0001"]
    assert S.select_training_subset(seqs, "all") == every
    assert S.select_training_subset(seqs, None) == every
    assert S.select_training_subset(seqs, 5) == every and S.select_training_subset(seqs, 9) == every
    for bad in (0, -1, 2.5, "some"):
        with pytest.raises(ValueError):
            S.select_training_subset(seqs, bad)


def test_write_subset_subject(make_subject, tmp_path):
    root = make_subject(n_frames=7, gt=True)  # train walk_0000..0004, interp 0005, extrap 0006
    out = tmp_path / "subset"
    S.write_subset_subject(root, out, ["walk_0001", "walk_0003"])
    sub = SubjectDir.open(out)
    assert sub.splits() == {"train": ["walk_0001", "walk_0003"], "interp": ["walk_0005"],
                            "extrap": ["walk_0006"]}
    assert sub.frame_ids() == ["walk_0001", "walk_0003", "walk_0005", "walk_0006"]
    assert sub.meta.name == "tiny" and sub.meta.extra["subset"]["train_frames"] == 2
    assert sub.meta.extra["subset"]["source_train_frames"] == 5
    ds = SubjectDataset(out, split="train")
    assert ds.ids == ["walk_0001", "walk_0003"] and ds.gt_path("walk_0001") is not None
    assert ds.minimal_body() is not None
    with pytest.raises(InputError, match="not in the train split"):
        S.write_subset_subject(root, tmp_path / "bad", ["walk_0005"])
    with pytest.raises(InputError, match="not empty"):
        S.write_subset_subject(root, out, ["walk_0000"])
    S.write_subset_subject(root, out, ["walk_0000"], force=True)
    assert SubjectDir.open(out).splits()["train"] == ["walk_0000"]


def test_smallest_sufficient_size():
    errors = {4: 9.0, 8: 5.0, 16: 6.5, 32: 4.2, 60: 4.0}
    assert S.smallest_sufficient_size(errors, 4.0, 1.5) == 32  # 8 is within 6 mm, 16 is not
    errors[16] = 5.9
    assert S.smallest_sufficient_size(errors, 4.0, 1.5) == 8
    assert S.smallest_sufficient_size({4: 9.0, 8: 7.0}, 4.0, 1.5) is None


def write_table(path, frames):
    path.write_text(json.dumps({"min_training_frames": frames, "ratio": 1.5,
                                "metric": "s2m_mm", "split": "extrap", "encoding": "local"}))
    return path


def test_few_frames_warning(tmp_path):
    table = write_table(tmp_path / "t.json", 8)
    line = S.few_frames_warning(4, table)
    assert line is not None and "4 training frame(s)" in line and "from 8 frames" in line
    assert "1.5x" in line and "extrap" in line
    assert S.few_frames_warning(8, table) is None
    assert S.few_frames_warning(2, write_table(tmp_path / "null.json", None)) is None
    assert S.few_frames_warning(2, tmp_path / "missing.json") is None
    with pytest.raises(InputError, match="min_training_frames"):
        S.few_frames_warning(2, write_table(tmp_path / "bad.json", "eight"))


def test_shipped_table_reads():
    """The package's table is valid (a measurement or null)."""
    table = json.loads(S.DATA_SIZE_TABLE.read_text())
    assert "min_training_frames" in table
    S.read_data_size_table()


def test_info_warns_below_the_measured_size(make_subject, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(cli, "COMMANDS", {"info": cli.COMMANDS["info"]})
    root = make_subject(n_frames=5)  # 3 training frames
    monkeypatch.setattr(S, "DATA_SIZE_TABLE", write_table(tmp_path / "t.json", 8))
    with pytest.warns(DataWarning, match="3 training frame"):
        assert cli.main(["info", str(root)]) == 0
    monkeypatch.setattr(S, "DATA_SIZE_TABLE", write_table(tmp_path / "t.json", 3))
    with warnings.catch_warnings():
        warnings.simplefilter("error", DataWarning)
        assert cli.main(["info", str(root)]) == 0
    capsys.readouterr()
