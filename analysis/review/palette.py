"""The colours of a review recording that carry meaning: the scene cloud coloured by
height above the table, the verdict colours of the per-step strip and the confidence plot,
and one colour per attempted primitive. None is orange, the rope's colour
(`recording.ROPE_COLOUR`), so the rope stands out of everything drawn around it."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import NDArray

Rgb = tuple[int, int, int]

# Height ramp: dark blue on the table, through teal, to pale cyan at HEIGHT_TOP_M and above
# (a strand crossing over another lies 1-2 cm up, one lifted by a gripper higher still).
HEIGHT_TOP_M = 0.03
HEIGHT_STOPS = np.array([0.0, 0.5, 1.0])
HEIGHT_RGB = np.array([(40, 50, 150), (30, 160, 170), (200, 245, 255)], np.float64)

RIGHT, WRONG = (46, 160, 67), (214, 39, 40)  # a prediction against the true label
FAILURE, SUCCESS = (148, 80, 200), (150, 150, 160)  # the true label: failed, or held
# Attempted primitives, in the order of their names in a recording; none of them orange.
PRIMITIVE_RGB: tuple[Rgb, ...] = (
    (31, 119, 180),
    (23, 190, 207),
    (188, 189, 34),
    (227, 119, 194),
    (140, 86, 75),
    (127, 127, 127),
    (44, 100, 60),
    (90, 90, 200),
)


def height_colours(points: NDArray[np.floating]) -> NDArray[np.uint8]:
    """(n, 3) RGB of points (n, 3) in the world frame (z up, the table at z = 0) by height."""
    t = np.clip(np.asarray(points, np.float64)[:, 2] / HEIGHT_TOP_M, 0.0, 1.0)
    rgb = np.stack([np.interp(t, HEIGHT_STOPS, HEIGHT_RGB[:, c]) for c in range(3)], axis=1)
    return np.rint(rgb).astype(np.uint8)


def primitive_colours(names: Iterable[str]) -> dict[str, Rgb]:
    """A colour for each primitive name: by sorted name, so a recording's primitives get
    different colours (up to eight of them) whatever order they come in."""
    return {n: PRIMITIVE_RGB[i % len(PRIMITIVE_RGB)] for i, n in enumerate(sorted(set(names)))}
