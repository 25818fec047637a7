"""The scene's bodies, built from textured boxes: the room, props, dragon, dromedary, car, robot,
book.

Object frames: origin at the centre of the footprint on the support, x along the object's length
(towards the head or the bonnet), y down, z across. Sizes are metres for ``scale = 1`` (toys about
40 cm long, like the paper's hand-held objects); every part is a closed box, so the objects have
real depth structure (legs, neck, wings, wheels stand out from the body).

Each class has its own texture statistics (see :mod:`bench.scenes.textures`): the room and its
props are ``mondrian`` / ``furniture``; dragon ``scales``, dromedary ``spots``, car ``stripes``,
book ``text``, robot ``rivets`` (held out of the committed samples).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from bench.scenes.shapes import STATIC_ID, Body, Quad, box, transform_quads
from edge.transforms import so3_exp

Vec3 = NDArray[np.float64]

ROOM_TEXELS_PER_M = 320.0
OBJECT_TEXELS_PER_M = 700.0

DYNAMIC_ID = 1
"""Object id of the dynamic object in the id buffer (the ground-truth mask is ``id == 1``)."""

# (centre, size) of each part, metres, object frame (y down: negative y is up).
Part = tuple[tuple[float, float, float], tuple[float, float, float]]

_DRAGON: list[Part] = [
    ((0.00, -0.13, 0.00), (0.22, 0.10, 0.11)),  # body
    ((0.13, -0.20, 0.00), (0.06, 0.14, 0.06)),  # neck
    ((0.20, -0.28, 0.00), (0.11, 0.06, 0.07)),  # head
    ((0.24, -0.32, 0.00), (0.02, 0.03, 0.09)),  # horns
    ((-0.15, -0.11, 0.00), (0.10, 0.05, 0.05)),  # tail
    ((-0.24, -0.08, 0.00), (0.09, 0.035, 0.035)),  # tail tip
    ((0.07, -0.04, 0.04), (0.04, 0.08, 0.04)),  # legs
    ((0.07, -0.04, -0.04), (0.04, 0.08, 0.04)),
    ((-0.07, -0.04, 0.04), (0.04, 0.08, 0.04)),
    ((-0.07, -0.04, -0.04), (0.04, 0.08, 0.04)),
]
_DRAGON_WINGS: list[tuple[tuple[float, float, float], float]] = [
    ((0.00, -0.22, 0.10), 0.5),  # (centre, tilt about x, rad)
    ((0.00, -0.22, -0.10), -0.5),
]
_DROMEDARY: list[Part] = [
    ((0.00, -0.21, 0.00), (0.26, 0.11, 0.12)),  # body
    ((0.00, -0.29, 0.00), (0.12, 0.06, 0.09)),  # hump
    ((0.16, -0.27, 0.00), (0.05, 0.15, 0.05)),  # neck
    ((0.21, -0.345, 0.00), (0.10, 0.05, 0.055)),  # head
    ((-0.14, -0.20, 0.00), (0.02, 0.09, 0.02)),  # tail
    ((0.095, -0.08, 0.04), (0.035, 0.16, 0.035)),  # legs
    ((0.095, -0.08, -0.04), (0.035, 0.16, 0.035)),
    ((-0.095, -0.08, 0.04), (0.035, 0.16, 0.035)),
    ((-0.095, -0.08, -0.04), (0.035, 0.16, 0.035)),
]
_ROBOT: list[Part] = [
    ((0.00, -0.06, 0.045), (0.06, 0.12, 0.05)),  # legs
    ((0.00, -0.06, -0.045), (0.06, 0.12, 0.05)),
    ((0.00, -0.20, 0.00), (0.11, 0.16, 0.17)),  # torso
    ((0.00, -0.20, 0.115), (0.05, 0.14, 0.05)),  # arms
    ((0.00, -0.20, -0.115), (0.05, 0.14, 0.05)),
    ((0.06, -0.22, 0.00), (0.02, 0.06, 0.10)),  # chest panel
    ((0.00, -0.325, 0.00), (0.09, 0.08, 0.09)),  # head
    ((0.00, -0.385, 0.00), (0.015, 0.04, 0.015)),  # antenna
]
_CAR: list[Part] = [
    ((0.00, -0.065, 0.00), (0.42, 0.075, 0.19)),  # chassis
    ((-0.03, -0.135, 0.00), (0.21, 0.065, 0.165)),  # cabin
    ((-0.20, -0.125, 0.00), (0.03, 0.02, 0.17)),  # spoiler
    ((0.215, -0.05, 0.00), (0.02, 0.03, 0.20)),  # bumper
    ((0.13, -0.035, 0.10), (0.075, 0.07, 0.03)),  # wheels
    ((0.13, -0.035, -0.10), (0.075, 0.07, 0.03)),
    ((-0.13, -0.035, 0.10), (0.075, 0.07, 0.03)),
    ((-0.13, -0.035, -0.10), (0.075, 0.07, 0.03)),
]


def _parts(parts: list[Part], kind: str, scale: float, rng: np.random.Generator) -> list[Quad]:
    quads: list[Quad] = []
    for centre, size in parts:
        c = scale * np.array(centre)
        s = scale * np.array(size)
        quads.extend(box(c, s, kind, OBJECT_TEXELS_PER_M, rng))
    return quads


def dragon(scale: float, rng: np.random.Generator, object_id: int = DYNAMIC_ID) -> Body:
    """A dragon: body, neck, horned head, two-part tail, four legs, two tilted wings."""
    quads = _parts(_DRAGON, "scales", scale, rng)
    for centre, tilt in _DRAGON_WINGS:
        wing = box(np.zeros(3), scale * np.array([0.16, 0.012, 0.14]), "scales",
                   OBJECT_TEXELS_PER_M, rng)
        quads.extend(transform_quads(wing, so3_exp(np.array([tilt, 0.0, 0.0])),
                                     scale * np.array(centre)))
    return Body("dragon", tuple(quads), object_id)


def dromedary(scale: float, rng: np.random.Generator, object_id: int = DYNAMIC_ID) -> Body:
    """A dromedary: body with one hump, long neck, head, tail, four long legs."""
    return Body("dromedary", tuple(_parts(_DROMEDARY, "spots", scale, rng)), object_id)


def car(scale: float, rng: np.random.Generator, object_id: int = DYNAMIC_ID) -> Body:
    """A toy car: chassis, cabin, spoiler, bumper, four wheels."""
    return Body("car", tuple(_parts(_CAR, "stripes", scale, rng)), object_id)


def robot(scale: float, rng: np.random.Generator, object_id: int = DYNAMIC_ID) -> Body:
    """A toy robot: two legs, a torso with a chest panel, two arms, a head with an antenna.

    Held out: no committed sample shows it, so a model trained on the samples never saw it; its
    scenes (``easy_robot``, ``hard_robot``, ...) are rendered on demand to check the trainer on an
    object it was not developed on."""
    return Body("robot", tuple(_parts(_ROBOT, "rivets", scale, rng)), object_id)


def book(scale: float, rng: np.random.Generator, object_id: int = STATIC_ID) -> Body:
    """A book standing upright, its cover facing -z (towards a camera in front of it)."""
    parts: list[Part] = [((0.0, -0.15, 0.0), (0.22, 0.30, 0.04))]
    return Body("book", tuple(_parts(parts, "text", scale, rng)), object_id)


OBJECT_MAKERS: dict[str, Callable[[float, np.random.Generator, int], Body]] = {
    "dragon": dragon,
    "dromedary": dromedary,
    "car": car,
    "robot": robot,
    "book": book,
}


def room(
    x_range: tuple[float, float],
    y_range: tuple[float, float],
    z_range: tuple[float, float],
    rng: np.random.Generator,
) -> Body:
    """The inside of a box room (walls, floor at ``y_range[1]``, ceiling at ``y_range[0]``)."""
    lo = np.array([x_range[0], y_range[0], z_range[0]])
    hi = np.array([x_range[1], y_range[1], z_range[1]])
    quads = box(0.5 * (lo + hi), hi - lo, "mondrian", ROOM_TEXELS_PER_M, rng, inward=True)
    return Body("room", tuple(quads), STATIC_ID)


def props(
    boxes: list[tuple[tuple[float, float, float], tuple[float, float, float]]],
    rng: np.random.Generator,
    name: str = "props",
) -> Body:
    """Static furniture: closed boxes ``(centre, size)`` in the room frame."""
    quads: list[Quad] = []
    for centre, size in boxes:
        quads.extend(box(np.array(centre), np.array(size), "furniture", ROOM_TEXELS_PER_M, rng))
    return Body(name, tuple(quads), STATIC_ID)
