"""scanimate.utils.io.replace_directory: a finished folder takes the place of another."""

from scanimate.utils.io import replace_directory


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
