"""Stage sets the Blendswap tests build (trimesh, no Blender): a 5 x 4 floor with two or three
walls, perhaps a ceiling and a landscape, and cameras placed the way artists place them."""

import math

import numpy as np
import trimesh

from demon_data.blendswap.scene_cameras import SceneCamera

LENGTH, WIDTH, HEIGHT = 5.0, 4.0, 2.6  # the set's floor: x in [-2.5, 2.5], y in [-2, 2]
INSIDE = (0.0, 0.3, 0.6)  # the set's middle, where the artist's camera looks


def box(size, centre):
    """An axis-aligned box of ``size`` around ``centre``."""
    result = trimesh.creation.box(size)
    result.apply_translation(centre)
    return result


def stage_set(walls, ceiling, landscape):
    """A set on a 5 x 4 floor at height 0 with ``walls`` (of "x-", "x+", "y+"), furniture, perhaps a
    ceiling, and perhaps a 600 x 400 landscape 0.3 below the set with a car and trees."""
    parts = [box((LENGTH, WIDTH, 0.1), (0, 0, -0.05)),
             box((2.0, 1.6, 0.5), (0.6, 0.9, 0.25)),  # a bed
             box((1.6, 0.8, 0.8), (-1.4, -0.6, 0.4)),  # a couch
             box((0.6, 0.6, 0.75), (1.6, -0.8, 0.375))]  # a table
    wall = {"x-": ((0.1, WIDTH, HEIGHT), (-LENGTH / 2 - 0.05, 0, HEIGHT / 2)),
            "x+": ((0.1, WIDTH, HEIGHT), (LENGTH / 2 + 0.05, 0, HEIGHT / 2)),
            "y+": ((LENGTH + 0.2, 0.1, HEIGHT), (0, WIDTH / 2 + 0.05, HEIGHT / 2))}
    parts += [box(*wall[side]) for side in walls]
    if ceiling:
        parts.append(box((LENGTH + 0.2, WIDTH + 0.1, 0.1), (0, 0.05, HEIGHT + 0.05)))
    if landscape:
        parts += [box((600, 400, 0.1), (0, 150, -0.35)), box((4.2, 1.8, 1.4), (6, 12, 0.4)),
                  *[box((0.4, 0.4, 3.0), (x, y, 1.2)) for x, y in ((-9, 20), (14, 35), (-30, 60))]]
    return trimesh.util.concatenate(parts)


def look_from(name, position, target, fov_deg=60.0, aspect=4 / 3):
    """A Blender-style camera at ``position`` looking at ``target`` (-z forward, +y up)."""
    backward = np.asarray(position, float) - np.asarray(target, float)
    backward /= np.linalg.norm(backward)
    right = np.cross([0.0, 0.0, 1.0], backward)
    right /= np.linalg.norm(right)
    up = np.cross(backward, right)
    tan_x = math.tan(math.radians(fov_deg) / 2)
    return SceneCamera(name, tuple(position), np.stack([right, up, backward], 1), (tan_x, tan_x / aspect))




def closed_room():
    """The three-walled set with a ceiling and its fourth wall: a room closed on every side."""
    front = box((LENGTH + 0.2, 0.1, HEIGHT), (0, -WIDTH / 2 - 0.05, HEIGHT / 2))
    return trimesh.util.concatenate([stage_set(("x-", "x+", "y+"), True, landscape=False), front])


HALL_LENGTH, HALL_WIDTH, HALL_HEIGHT = 6.0, 1.6, 2.5  # x in [0, 6], y in [-0.8, 0.8]


def hallway():
    """A closed hallway with a wardrobe against one wall and open shelves against the other."""
    parts = [box((HALL_LENGTH, HALL_WIDTH, 0.1), (HALL_LENGTH / 2, 0, -0.05)),
             box((HALL_LENGTH, HALL_WIDTH, 0.1), (HALL_LENGTH / 2, 0, HALL_HEIGHT + 0.05)),
             box((HALL_LENGTH, 0.1, HALL_HEIGHT), (HALL_LENGTH / 2, HALL_WIDTH / 2 + 0.05, HALL_HEIGHT / 2)),
             box((HALL_LENGTH, 0.1, HALL_HEIGHT), (HALL_LENGTH / 2, -HALL_WIDTH / 2 - 0.05, HALL_HEIGHT / 2)),
             box((0.1, HALL_WIDTH, HALL_HEIGHT), (-0.05, 0, HALL_HEIGHT / 2)),
             box((0.1, HALL_WIDTH, HALL_HEIGHT), (HALL_LENGTH + 0.05, 0, HALL_HEIGHT / 2)),
             box((1.2, 0.55, 2.0), (2.6, HALL_WIDTH / 2 - 0.275, 1.0))]  # the wardrobe
    for height in (0.4, 0.8, 1.2, 1.6):  # the shelves: planks on two sides
        parts.append(box((1.0, 0.3, 0.03), (4.5, -HALL_WIDTH / 2 + 0.15, height)))
    parts += [box((0.03, 0.3, 1.7), (x, -HALL_WIDTH / 2 + 0.15, 0.85)) for x in (4.0, 5.0)]
    return trimesh.util.concatenate(parts)


def open_scene():
    """Outdoors: a 200 x 200 ground with a car, a shed, a bench and trees."""
    parts = [box((200, 200, 0.1), (0, 0, -0.05)), box((4.2, 1.8, 1.4), (0, 0, 0.7)),
             box((3.0, 2.5, 2.4), (-5, 4, 1.2)), box((1.6, 0.5, 0.5), (3.5, -1.5, 0.25)),
             *[box((0.4, 0.4, 4.0), (x, y, 2.0)) for x, y in ((4, 5), (-8, -3), (7, 9), (-2, 12))]]
    return trimesh.util.concatenate(parts)


#: Scenes and their artist's camera: ``name: (builder, camera)``, the camera inside, at the open
#: side and outside a set, in a closed room, down a hallway, and outdoors.
CAMERA_CASES = {
    "camera inside a stage set": (lambda: stage_set(("x-", "x+", "y+"), False, landscape=True),
                                  look_from("Camera", (1.6, -1.3, 1.6), (-1.0, 1.0, 0.7))),
    "camera at the open side": (lambda: stage_set(("x-", "x+", "y+"), True, landscape=True),
                                look_from("Camera", (0.0, -2.0, 1.7), INSIDE)),
    "camera outside a stage set": (lambda: stage_set(("x-", "x+", "y+"), False, landscape=True),
                                   look_from("Camera", (0.0, -5.0, 1.7), INSIDE)),
    "camera outside a two-walled set": (lambda: stage_set(("x-", "y+"), True, landscape=True),
                                        look_from("Camera", (4.0, -4.5, 1.7), INSIDE)),
    "camera in a closed room": (closed_room, look_from("Camera", (0.0, -1.5, 1.6), INSIDE)),
    "camera down a hallway": (hallway, look_from("Camera", (0.4, 0.0, 1.6), (HALL_LENGTH, 0.0, 1.0))),
    "camera outdoors": (open_scene, look_from("Camera", (1.0, -9.0, 1.7), (0.0, 0.0, 0.8))),
}
