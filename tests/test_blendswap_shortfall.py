"""What a Blendswap scene could not make (the main rejection and its hint), and the annotation
preview framed on the volumes (trimesh scenes, no Blender)."""

import numpy as np
import pytest
import trimesh
from PIL import Image

from demon_data.annotations.format import Annotation, Box
from demon_data.blendswap.annotation_preview import height_map, write_preview
from demon_data.blendswap.sampling import PairSampler
from demon_data.blendswap.shortfall import GENERIC, HINTS, main_rejection, nothing_made, scene_yields
from demon_data.blendswap.space import SceneSpace
from demon_data.executors import counters_of_scene, scene_counters


def test_the_main_rejection_is_the_most_frequent_cause_with_its_hint():
    main = main_rejection({"too_close": 30, "pair_given_up": 50, "mostly_backdrop": 20})
    assert (main.reason, main.count, main.total) == ("too close", 30, 100)  # a pair given up follows from the others
    assert main.text() == f"main rejection: too close, 30 of 100 rejections (30%): {HINTS['too close']}"
    assert main_rejection({"pair given up": 8}).reason == "pair given up"  # alone, it is the one known
    assert main_rejection({}) is None and main_rejection({"vertical": 0}) is None


def test_where_no_pair_ran_out_the_rendered_views_cost_the_pairs():
    reasons = {"wide_baseline": 65, "low_visibility": 4, "flat_view": 13}
    assert main_rejection(reasons).text().startswith("main rejection: flat view, 13 of 82 rejections (16%)")
    # A pair given up: the proposals ran out, their most frequent rejection is the cause.
    assert main_rejection({**reasons, "pair_given_up": 1}).reason == "wide baseline"


def test_a_reason_the_table_does_not_know_gets_the_generic_hint():
    main = main_rejection({"rejected by a check added later": 7})
    assert main.text().endswith(GENERIC) and "--decisions" in GENERIC


def test_scenes_short_of_what_was_asked_and_nothing_made():
    yields = scene_yields({"kitchen": 4, "garage": 4}, {"kitchen": 4},
                          {"kitchen": {"vertical": 2}, "garage": {"not free": 90, "too close": 10}})
    assert [scene.short for scene in yields] == [False, True]
    assert yields[1].line() == ("scene garage: 0 of 4 pairs written; main rejection: not free, 90 of 100 "
                                f"rejections (90%): {HINTS['not free']}")
    assert nothing_made("notes", yields) is None  # the kitchen made its pairs
    assert nothing_made("notes", yields[1:]) == f"notes: nothing made: {yields[1].line()}"
    assert nothing_made("notes", []) is None  # a task given no shard


def test_counters_by_scene_round_trip():
    counters = {"pairs": 3, **scene_counters("a: b", {"rejected: too close": 2}), **scene_counters("a", {"x": 1})}
    assert counters_of_scene("a: b", counters) == {"rejected: too close": 2}
    assert counters_of_scene("a", counters) == {"x": 1}


def _room_on_a_huge_ground():
    """A 4 x 3 x 2.5 room with a table on a 600 x 600 ground around it."""
    parts = [((600, 600, 0.1), (0, 0, -0.05)), ((4, 0.1, 2.5), (0, 1.55, 1.25)), ((4, 0.1, 2.5), (0, -1.55, 1.25)),
             ((0.1, 3, 2.5), (2.05, 0, 1.25)), ((0.1, 3, 2.5), (-2.05, 0, 1.25)), ((1.0, 0.6, 0.75), (1.0, 0.8, 0.375))]
    boxes = []
    for size, centre in parts:
        box = trimesh.creation.box(size)
        box.apply_translation(centre)
        boxes.append(box)
    return SceneSpace(trimesh.util.concatenate(boxes))


@pytest.mark.slow
def test_the_preview_frames_the_volumes_not_the_scene(tmp_path):
    space = _room_on_a_huge_ground()
    cameras, look_at = Box((-0.8, -0.5, 1.5), (2.0, 1.6, 0.8)), Box((0.8, 0.6, 0.8), (1.6, 1.0, 1.0))
    annotation = Annotation("room.blend", None, 1.0, (cameras,), (look_at,), name="room")
    heights, (x0, x1, y0, y1) = height_map(space, annotation)
    assert cameras.size[0] / (x1 - x0) > 0.4  # the room's camera volume spans a large part of the top view
    assert -2.0 - 1.0 < x0 < -1.8 and 1.6 < x1 < 2.0 + 1.0
    assert np.isfinite(heights).all()  # the ground under the frame: the scene's triangles, clipped to it
    pairs = PairSampler(space, annotation, 64, 48).sample_pairs(np.random.default_rng(0), 2)
    assert pairs
    plain = write_preview(tmp_path / "plain.png", space, annotation)
    sampled = write_preview(tmp_path / "pairs.png", space, annotation, pairs)
    assert Image.open(sampled).size[0] > 1.5 * Image.open(plain).size[0]  # the views' ray-cast depth beside it
