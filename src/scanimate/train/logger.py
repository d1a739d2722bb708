"""Run logging: TensorBoard scalars and images, passed around as an object (no globals)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


class RunLogger:
    """Writes TensorBoard event files under ``log_dir``; a disabled logger does nothing
    (non-zero ranks, tests).

    Args:
        log_dir: folder of the event files.
        enabled: False makes every call a no-op.
        every: scalars are written every ``every`` steps (and always at the last step).
    """

    def __init__(self, log_dir: str | Path, enabled: bool = True, every: int = 10):
        self.every = max(1, int(every))
        self._writer = None
        if enabled:
            from torch.utils.tensorboard import SummaryWriter

            self._writer = SummaryWriter(str(log_dir))

    @property
    def enabled(self) -> bool:
        return self._writer is not None

    def scalars(self, prefix: str, values: dict[str, float], step: int, last: bool = False
                ) -> None:
        """Each value as ``prefix/name`` at ``step`` (subsampled by ``every``)."""
        if self._writer is None or (step % self.every and not last):
            return
        for name, value in values.items():
            self._writer.add_scalar(f"{prefix}/{name}", float(value), step)

    def image(self, tag: str, image: np.ndarray, step: int) -> None:
        """An (H, W, 3) uint8 image."""
        if self._writer is not None:
            self._writer.add_image(tag, np.asarray(image), step, dataformats="HWC")

    def flush(self) -> None:
        if self._writer is not None:
            self._writer.flush()

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
