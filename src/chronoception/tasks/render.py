"""``rgb_array`` rendering of the interval task, drawn with plain numpy (no display, no fonts).

The image (``HEIGHT`` x ``WIDTH`` x 3, uint8) has three bands:

* top: the episode's hidden phases, one block per step (init grey, tone 1 orange,
  interval blue, tone 2 red) -- what the agent does *not* see;
* middle: the cue it sees for each step (init grey, tone yellow for both tones, interval
  blue);
* bottom: the last observation's sensor frames as a heat map (rows: sensors; columns:
  the ``max_frames`` frame slots, time left to right; dark columns: no frame), each image
  scaled to its own minimum and maximum.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ["CUE_COLOURS", "HEIGHT", "PHASE_COLOURS", "WIDTH", "render_rgb"]

HEIGHT, WIDTH = 240, 360
_MARGIN = 8
_BAND = 28
_BACKGROUND = (250, 250, 250)
_EMPTY = (40, 40, 40)

#: colour of each phase (init, tone1, interval, tone2)
PHASE_COLOURS = np.array(
    [(160, 160, 160), (240, 150, 30), (60, 110, 200), (200, 40, 40)], dtype=np.uint8
)
#: colour of each cue (init, tone, interval): both tones look alike
CUE_COLOURS = np.array([(160, 160, 160), (235, 200, 50), (60, 110, 200)], dtype=np.uint8)
_CUE_OF_PHASE = np.array([0, 1, 2, 1])

# a perceptually ordered map (dark blue -> teal -> yellow), interpolated linearly
_MAP_AT = np.array([0.0, 0.5, 1.0])
_MAP_RGB = np.array([(40, 30, 110), (30, 150, 140), (250, 230, 40)], dtype=np.float64)


def _blocks(image: NDArray[np.uint8], top: int, colours: NDArray[np.uint8]) -> None:
    """One block per step in a band starting at row ``top``; the newest at the right when
    the episode has more steps than fit."""
    width = WIDTH - 2 * _MARGIN
    n = len(colours)
    block = max(4, min(40, width // max(n, 1)))
    shown = colours[-(width // block) :]
    for i, colour in enumerate(shown):
        x0 = _MARGIN + i * block
        image[top : top + _BAND, x0 : x0 + block - 2] = colour


def _heat_map(frames: NDArray[np.float64], slots: int) -> NDArray[np.uint8]:
    """[M, slots, 3] colours of ``frames`` [n, M] (n <= slots)."""
    n, m = frames.shape
    out = np.empty((max(m, 1), slots, 3), dtype=np.uint8)
    out[:] = _EMPTY
    if n == 0 or m == 0:
        return out
    values = frames.T
    finite = np.isfinite(values)
    if finite.any():
        low, high = float(values[finite].min()), float(values[finite].max())
        scaled = (values - low) / (high - low) if high > low else np.full(values.shape, 0.5)
        rgb = np.stack([np.interp(scaled, _MAP_AT, _MAP_RGB[:, c]) for c in range(3)], -1)
        colours = np.where(finite[..., None], rgb, 0.0).astype(np.uint8)
        out[:, :n] = colours
    return out


def render_rgb(
    phases: Sequence[int], frames: NDArray[np.float64], max_frames: int
) -> NDArray[np.uint8]:
    """The image of an episode so far: ``phases`` of its steps (reset included) and the last
    observation's real ``frames`` [n, M]."""
    image = np.empty((HEIGHT, WIDTH, 3), dtype=np.uint8)
    image[:] = _BACKGROUND
    phase_codes = np.asarray(phases, dtype=np.int64)
    _blocks(image, _MARGIN, PHASE_COLOURS[phase_codes])
    _blocks(image, 2 * _MARGIN + _BAND, CUE_COLOURS[_CUE_OF_PHASE[phase_codes]])
    top = 3 * _MARGIN + 2 * _BAND
    area_h, area_w = HEIGHT - top - _MARGIN, WIDTH - 2 * _MARGIN
    heat = _heat_map(np.asarray(frames, dtype=np.float64), max(max_frames, 1))
    # nearest-neighbour scaling of the [M, slots] map onto the drawing area
    rows = np.minimum((np.arange(area_h) * heat.shape[0]) // area_h, heat.shape[0] - 1)
    cols = np.minimum((np.arange(area_w) * heat.shape[1]) // area_w, heat.shape[1] - 1)
    image[top : top + area_h, _MARGIN : _MARGIN + area_w] = heat[rows][:, cols]
    return image
