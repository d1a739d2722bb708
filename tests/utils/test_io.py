"""scanimate.utils.io: a finished folder takes the place of another (replace_directory,
staged_directory), and arrays saved at a chosen zlib level read back (atomic_save_npz)."""

import numpy as np
import pytest

from scanimate.utils.io import atomic_save_npz, replace_directory, staged_directory


def test_replace_directory_new_and_existing(tmp_path):
    out = tmp_path / "out"
    first = tmp_path / ".out.tmp1"
    first.mkdir()
    (first / "a.txt").write_text("one")
    replace_directory(first, out)
    assert (out / "a.txt").read_text() == "one" and not first.exists()
    second = tmp_path / ".out.tmp2"
    second.mkdir()
    (second / "b.txt").write_text("two")
    replace_directory(second, out)
    assert sorted(p.name for p in out.iterdir()) == ["b.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # nothing left aside


def test_save_npz_at_a_zlib_level_reads_back_and_trades_size_for_time(tmp_path):
    rng = np.random.default_rng(0)
    arrays = {"steps": rng.integers(0, 4, 200_000).astype(np.int32),
              "label": np.array("frame"), "empty": np.zeros((0, 3))}
    for level in (1, 9):
        atomic_save_npz(tmp_path / f"l{level}.npz", arrays, level=level)
        with np.load(tmp_path / f"l{level}.npz") as back:
            assert sorted(back.files) == sorted(arrays)
            for key, value in arrays.items():
                assert back[key].dtype == value.dtype and np.array_equal(back[key], value)
    assert (tmp_path / "l9.npz").stat().st_size < (tmp_path / "l1.npz").stat().st_size
    with pytest.raises(ValueError, match="1 to 9"):
        atomic_save_npz(tmp_path / "bad.npz", arrays, level=0)
    assert not (tmp_path / "bad.npz").exists()


def test_a_staged_folder_replaces_its_target_only_when_complete(tmp_path):
    out = tmp_path / "deep" / "out"
    with staged_directory(out) as tmp:
        (tmp / "a.txt").write_text("first")
        assert not out.exists() and tmp.parent == out.parent
    assert (out / "a.txt").read_text() == "first"
    with pytest.raises(RuntimeError, match="half way"):
        with staged_directory(out) as tmp:
            (tmp / "b.txt").write_text("second")
            raise RuntimeError("half way")
    assert sorted(p.name for p in out.iterdir()) == ["a.txt"]  # the old one, untouched
    assert sorted(p.name for p in out.parent.iterdir()) == ["out"]  # no staging left
