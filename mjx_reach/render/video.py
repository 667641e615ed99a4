"""Frames of a trace with the step, distance and success radii stamped on; grids; MP4/GIF files."""

from __future__ import annotations

import functools
import warnings
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from hardware import widowx
from mjx_reach.render.capture import Trace


@functools.lru_cache(maxsize=8)
def _font(size: int):
    return ImageFont.load_default(size=size)


def overlay(
    image: np.ndarray, step: int, steps: int, distance: float, label: str = ""
) -> np.ndarray:
    """The image with step, distance and the success radii (green where reached) stamped on."""
    im = Image.fromarray(image)
    draw = ImageDraw.Draw(im, "RGBA")
    size = max(8, im.height // 18)
    font = _font(size)
    draw.rectangle([0, 0, im.width, 2 * size + 8], fill=(0, 0, 0, 150))
    draw.text(
        (4, 2), f"step {step}/{steps}   d = {distance * 1000:.1f} mm", fill="white", font=font
    )
    if label:
        draw.text((im.width - 4, 2), label, fill="white", font=font, anchor="ra")
    x = 4
    for radius in widowx.SUCCESS_THRESHOLDS:
        text = f"{radius * 1000:g}"
        width = draw.textlength(text, font=font) + 6
        reached = distance <= radius
        draw.rectangle(
            [x, size + 5, x + width, 2 * size + 6],
            fill=(0, 170, 0, 255) if reached else (90, 90, 90, 255),
        )
        draw.text((x + 3, size + 5), text, fill="white", font=font)
        x += width + 3
    draw.text((x + 2, size + 5), "mm", fill="white", font=font)
    return np.asarray(im)


def render_trace(renderer, trace: Trace, stride: int = 1) -> list[np.ndarray]:
    """Overlaid frames of every ``stride``-th step of a trace (the last step always)."""
    distance = trace.distance
    last = len(trace.ee) - 1
    steps = sorted({*range(0, last + 1, stride), last})
    frames = []
    for t in steps:
        image = renderer.frame(trace.joints[t], trace.goal, trace.ee[: t + 1])
        frames.append(overlay(image, t, trace.steps, float(distance[t]), trace.label))
    return frames


def tile(videos: list[list[np.ndarray]], cols: int) -> list[np.ndarray]:
    """Videos of equal frame size tiled into a grid; short ones hold their last frame."""
    length = max(len(v) for v in videos)
    h, w, _ = videos[0][0].shape
    rows = -(-len(videos) // cols)
    frames = []
    for t in range(length):
        canvas = np.zeros((rows * h, cols * w, 3), dtype=np.uint8)
        for i, video in enumerate(videos):
            r, c = divmod(i, cols)
            canvas[r * h : (r + 1) * h, c * w : (c + 1) * w] = video[min(t, len(video) - 1)]
        frames.append(canvas)
    return frames


def write_video(path, frames: list[np.ndarray], fps: float = 10.0) -> Path:
    """Write frames to ``.mp4`` (H.264 through imageio-ffmpeg) or ``.gif`` (looping)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".gif":
        images = [Image.fromarray(f) for f in frames]
        images[0].save(
            path,
            save_all=True,
            append_images=images[1:],
            loop=0,
            duration=round(1000 / fps),
            optimize=True,
        )
        return path
    import imageio.v2 as imageio

    with warnings.catch_warnings():  # JAX warns of any fork; ffmpeg's fork execs at once
        warnings.filterwarnings("ignore", "os.fork", RuntimeWarning)
        with imageio.get_writer(path, fps=fps, codec="libx264", quality=7, macro_block_size=8) as w:
            for frame in frames:
                w.append_data(frame)
    return path
