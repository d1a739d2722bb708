"""MP4 writing (H.264 via imageio-ffmpeg) and simple frame composition.

Videos are written with libx264 in yuv420p (what browsers, QuickTime and slides play), so the
frame size is padded to even numbers. Writing is atomic: frames go to a hidden temporary file
next to the destination, which is renamed over it only when the encoder has finished.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

WHITE = (255, 255, 255)


def _even(image: np.ndarray) -> np.ndarray:
    """Pad an (H, W, 3) image by repeating its last row / column to even H and W."""
    h, w = image.shape[:2]
    if h % 2 or w % 2:
        image = np.pad(image, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")
    return image


def _as_rgb8(frame: np.ndarray) -> np.ndarray:
    """(H, W), (H, W, 3) or (H, W, 4) uint8 (or float in [0, 1]) -> (H, W, 3) uint8."""
    frame = np.asarray(frame)
    if frame.dtype != np.uint8:
        frame = np.round(np.clip(frame, 0.0, 1.0) * 255).astype(np.uint8)
    if frame.ndim == 2:
        frame = np.repeat(frame[:, :, None], 3, axis=2)
    if frame.ndim != 3 or frame.shape[2] not in (3, 4):
        raise ValueError(f"frames must be (H, W, 3) images, got shape {frame.shape}")
    return np.ascontiguousarray(frame[:, :, :3])


def write_video(
    path: str | Path, frames: Iterable[np.ndarray], fps: float, quality: int = 20
) -> int:
    """Encode frames as an H.264 MP4, atomically.

    Args:
        path: destination ``.mp4``; parent folders are created.
        frames: (H, W, 3) uint8 images (a list or any iterator), all of one size.
        fps: frames per second (> 0).
        quality: x264 constant rate factor (0 lossless .. 51 worst; 18-23 is visually good).

    Returns:
        the number of frames written.

    Raises:
        ValueError: no frames, frames of different sizes, or fps <= 0. ``path`` is untouched.
    """
    import imageio.v2 as imageio

    if not fps or fps <= 0:
        raise ValueError(f"fps must be > 0, got {fps}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".mp4", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    count, shape, writer = 0, None, None
    try:
        for frame in frames:
            frame = _even(_as_rgb8(frame))
            if shape is None:
                shape = frame.shape
                writer = imageio.get_writer(
                    tmp, format="FFMPEG", mode="I", fps=float(fps), codec="libx264",
                    pixelformat="yuv420p", macro_block_size=1, ffmpeg_log_level="error",
                    output_params=["-crf", str(int(quality)), "-movflags", "+faststart"],
                )
            elif frame.shape != shape:
                raise ValueError(f"frame {count} is {frame.shape[1]}x{frame.shape[0]}, "
                                 f"the first was {shape[1]}x{shape[0]}")
            writer.append_data(frame)
            count += 1
        if writer is None:
            raise ValueError("no frames to write")
        writer.close()
        writer = None
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        if writer is not None:
            with contextlib.suppress(Exception):
                writer.close()
        with contextlib.suppress(OSError):
            tmp.unlink()
    return count


def read_video_info(path: str | Path) -> tuple[int, float]:
    """(frame_count, fps) of a video file, counting decoded frames."""
    import imageio.v2 as imageio

    reader = imageio.get_reader(Path(path), format="FFMPEG")
    try:
        fps = float(reader.get_meta_data()["fps"])
        count = int(reader.count_frames())
    finally:
        reader.close()
    return count, fps


def read_video_frames(path: str | Path) -> list[np.ndarray]:
    """All frames of a video as (H, W, 3) uint8 images (for tests and small clips)."""
    import imageio.v2 as imageio

    reader = imageio.get_reader(Path(path), format="FFMPEG")
    try:
        return [np.asarray(frame)[:, :, :3] for frame in reader]
    finally:
        reader.close()


def label(image: np.ndarray, text: str, colour=(20, 20, 20)) -> np.ndarray:
    """A copy of an (H, W, 3) uint8 image with ``text`` drawn at its top left (on a light box)."""
    from PIL import Image, ImageDraw

    canvas = Image.fromarray(np.ascontiguousarray(image))
    draw = ImageDraw.Draw(canvas)
    left, top, right, bottom = draw.textbbox((4, 3), text)
    draw.rectangle((left - 2, top - 2, right + 2, bottom + 2), fill=(255, 255, 255))
    draw.text((4, 3), text, fill=colour)
    return np.asarray(canvas)


def side_by_side(
    images: Sequence[np.ndarray], labels: Sequence[str] | None = None, gap: int = 0
) -> np.ndarray:
    """Concatenate images horizontally.

    Args:
        images: (H_i, W_i, 3) uint8 images; shorter ones are padded with white at the bottom.
        labels: optional text per image, drawn at its top left.
        gap: white columns between images.

    Returns:
        (max H_i, sum W_i + gap * (n - 1), 3) uint8.
    """
    if not len(images):
        raise ValueError("side_by_side needs at least one image")
    if labels is not None and len(labels) != len(images):
        raise ValueError(f"{len(labels)} labels for {len(images)} images")
    tiles = [_as_rgb8(im) for im in images]
    height = max(t.shape[0] for t in tiles)
    parts = []
    for i, tile in enumerate(tiles):
        if labels is not None and labels[i]:
            tile = label(tile, labels[i])
        if tile.shape[0] < height:
            pad = np.full((height - tile.shape[0], tile.shape[1], 3), WHITE, np.uint8)
            tile = np.concatenate([tile, pad], axis=0)
        if i and gap:
            parts.append(np.full((height, gap, 3), WHITE, np.uint8))
        parts.append(tile)
    return np.concatenate(parts, axis=1)
