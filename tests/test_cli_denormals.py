"""Commands flush denormal floats while they run and leave the caller's mode as it was."""

from scanimate.cli import flushed_denormals, main

TINY = float.fromhex("0x0.0000000000001p-1022")  # the smallest denormal double


def test_flushed_inside_and_restored_after():
    assert TINY * 1.0 == TINY
    with flushed_denormals():
        assert TINY * 1.0 == 0.0
    assert TINY * 1.0 == TINY


def test_a_failing_command_restores_the_mode(tmp_path, capsys):
    assert main(["info", str(tmp_path / "missing")]) == 2
    assert "error" in capsys.readouterr().err
    assert TINY * 1.0 == TINY
