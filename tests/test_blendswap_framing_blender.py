"""The scene's own cameras decide the volumes in .blend scenes: an interior with windows and an open
front (built here), a hallway whose camera arrives through a collection instance, and the real
bedroom in ../shared/realscenes (skipped when absent). Shared fractions are measured with ray
casts (128 x 96), renders are tiny."""

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("bpy")

from blender_scenes import INTERIOR, hallway_with_a_linked_camera, windowed_interior  # noqa: E402
from demon_data.annotations.format import load_annotation  # noqa: E402
from demon_data.cli import main  # noqa: E402
from stage_sets import HALL_LENGTH, HALL_WIDTH, hallway, look_from  # noqa: E402

pytestmark = pytest.mark.blender

BEDROOM = Path(__file__).resolve().parents[1] / ".." / "shared" / "realscenes" / "engineer_sleep" / "bedroom.blend"
INTERIOR_CAMERA = look_from("Camera", (2.2, -1.6, 1.6), (-1.5, 1.5, 0.8))


def _median_shared(scene, annotation, pairs=4):
    """The median shared fraction of the views sampled for ``annotation`` in the opened ``scene``,
    each cast at 128 x 96 against all of the scene's cameras (the sampler frames by the annotation's)."""
    from demon_data.blendswap.framing import SceneFraming
    from demon_data.blendswap.opened_scene import preview_sampler

    sampler = preview_sampler(scene, annotation)
    sampled = sampler.sample_pairs(np.random.default_rng(0), pairs)
    assert sampled, sampler.rejections
    measure = SceneFraming(scene.space, scene.cameras, 0.0)
    return float(np.median([measure.measure(view) for pair in sampled for view in (pair.camera1, pair.camera2)]))


@pytest.mark.slow
def test_a_camera_a_collection_instance_places_is_found_and_decides(tmp_path, capsys):
    """The hallway of the issue: its one camera (the active one) is reached only through the linked set's instance."""
    path = hallway_with_a_linked_camera(tmp_path / "hallway.blend", hallway(),
                                        look_from("Camera", (0.4, 0.0, 1.6), (HALL_LENGTH, 0.0, 1.0)))
    out = tmp_path / "hallway.json"
    capsys.readouterr()
    assert main(["annotate", str(path), "--out", str(out), "--preview-pairs", "1", "--samples", "1"]) == 0
    printed = capsys.readouterr().out
    assert "cameras: Camera; deciding: Camera" in printed and "the space the scene's cameras Camera stand in" in printed
    annotation = load_annotation(out)
    assert annotation.framing.cameras == ("Camera",)
    corners = np.concatenate([box.corners() for box in annotation.camera_volumes])
    assert np.all((corners[:, 0] > 0) & (corners[:, 0] < HALL_LENGTH)) and np.all(np.abs(corners[:, 1]) < HALL_WIDTH / 2)
    largest = max(annotation.camera_volumes, key=lambda box: box.size[0] * box.size[1])
    assert largest.size[0] > 0.6 and largest.size[1] > 0.3  # room to move down the hallway, not a shelf's depth


@pytest.fixture(scope="module")
def interior(tmp_path_factory):
    directory = tmp_path_factory.mktemp("interior")
    return windowed_interior(directory / "interior.blend", INTERIOR_CAMERA)


@pytest.mark.slow
def test_an_interior_with_windows_and_an_open_front_is_framed_by_its_camera(interior, tmp_path, capsys):
    from demon_data.blendswap.opened_scene import open_scene

    annotations = tmp_path / "annotations"
    out = annotations / "interior.json"
    capsys.readouterr()
    assert main(["annotate", str(interior), "--out", str(out), "--preview-pairs", "1", "--samples", "1"]) == 0
    printed = capsys.readouterr().out
    assert "camera space: the space the scene's cameras Camera stand in and see" in printed
    annotation = load_annotation(out)
    corners = np.concatenate([box.corners() for box in annotation.camera_volumes])
    (x0, x1), (y0, y1) = INTERIOR["x"], INTERIOR["y"]
    assert np.all(corners[:, 0] > x0) and np.all(corners[:, 0] < x1) and np.all(corners[:, 1] < y1)  # not past a wall
    centre = np.mean(corners, 0)
    assert x0 < centre[0] < x1 and y0 < centre[1] < y1
    assert _median_shared(open_scene(interior), annotation) >= 0.3
    shards = tmp_path / "shards"
    assert main(["render-blendswap", "--scenes", str(interior.parent), "--annotations", str(annotations), "--n", "1",
                 "--size", "32x24", "--samples", "1", "--no-auto-exposure", "--workers", "0", "--quiet",
                 "--out", str(shards)]) == 0
    printed = capsys.readouterr().out
    assert "evidence: 1 scenes framed by their own cameras (views share at least 30%" in printed
    assert list(shards.rglob("*.tar*")) or list(shards.rglob("*.shard*")) or any(shards.iterdir())


@pytest.mark.slow
@pytest.mark.skipif(not BEDROOM.is_file(), reason=f"real scene not found at {BEDROOM}")
def test_the_real_bedroom_is_framed_by_its_cameras():
    from demon_data.blendswap.opened_scene import open_scene
    from demon_data.blendswap.proposal import propose

    scene = open_scene(BEDROOM)
    proposal = propose(scene.space, scene.bounds, scene.cameras + scene.panoramic, BEDROOM.name, None, 1.0)
    assert proposal.free_space.cameras == ("Camera",)  # bakeCamera stands against a surface: it shows nothing
    assert [line.split(":")[0] for line in proposal.free_space.unused] == ["bakeCamera"]
    assert _median_shared(scene, proposal.annotation) >= 0.3
