"""Progress bars draw a few lines in a log, and redraw as tqdm does on a terminal."""

import io
import re
import time

import pytest

from scanimate.utils.progress import LOG_INTERVAL_S, is_terminal, progress_bar


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


class Clock:
    """A clock that the test moves: ``now`` seconds (it starts at the real time, as a bar's
    start time does)."""

    def __init__(self):
        self.now = time.time()

    def __call__(self) -> float:
        return self.now


def _drawings(text: str) -> list[str]:
    """The bar states written: tqdm starts each with a carriage return."""
    return [s for s in re.split(r"[\r\n]+", text) if s.strip()]


def _run(stream, updates: int = 1000, step_s: float = 0.1, refresh_each: bool = False) -> str:
    """A bar of ``updates`` updates ``step_s`` seconds apart, a postfix set at each (as the
    trainer sets its losses), closed at the end."""
    bar = progress_bar(total=updates, desc="stage", file=stream, mininterval=1.0)
    clock = Clock()
    bar._time = clock  # tqdm reads its clock here
    for i in range(updates):
        clock.now += step_s
        bar.set_postfix({"loss": f"{1.0 / (i + 1):.4f}"}, refresh=refresh_each)
        bar.update(1)
    bar.close()
    return stream.getvalue()


@pytest.mark.parametrize("refresh_each", [False, True])
def test_a_bar_in_a_log_writes_a_few_lines(refresh_each):
    text = _run(io.StringIO(), refresh_each=refresh_each)
    lines = _drawings(text)
    # 100 s of updates: the first state, one every LOG_INTERVAL_S, the last
    assert 2 <= len(lines) <= 2 + 100 / LOG_INTERVAL_S + 1, lines
    assert "1000/1000" in lines[-1] and "loss=0.0010" in lines[-1]
    assert len(text) < 1000


def test_a_bar_on_a_terminal_redraws_as_tqdm_does():
    lines = _drawings(_run(Terminal()))
    assert len(lines) > 50  # about one per second (mininterval=1.0) of the 100 s
    assert "1000/1000" in lines[-1]


def test_a_disabled_bar_writes_nothing():
    stream = io.StringIO()
    bar = progress_bar(total=10, file=stream, disable=True)
    for _ in range(10):
        bar.update(1)
    bar.close()
    assert stream.getvalue() == ""


def test_is_terminal():
    assert is_terminal(Terminal()) and not is_terminal(io.StringIO())
    closed = io.StringIO()
    closed.close()
    assert not is_terminal(closed) and not is_terminal(None)
