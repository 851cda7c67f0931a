"""A real interior (../shared/realscenes/engineer_sleep): annotate finds the bedroom, render-blendswap
pairs from it verify, warp and are exposed (tiny renders)."""

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("bpy")

from blender_scenes import linear_luminance  # noqa: E402
from demon_data.cli import main  # noqa: E402
from demon_data.shards.reader import iter_pair_samples  # noqa: E402
from warping import warp_errors  # noqa: E402

SCENE = Path(__file__).resolve().parents[1] / ".." / "shared" / "realscenes" / "engineer_sleep"
pytestmark = [pytest.mark.blender, pytest.mark.slow,
              pytest.mark.skipif(not (SCENE / "bedroom.blend").is_file(), reason=f"real scene not found at {SCENE}")]


@pytest.fixture(scope="module")
def annotated(tmp_path_factory):
    """The proposal as annotate makes it, and the bedroom's floor outline from the scene itself."""
    from demon_data.blendswap.opened_scene import open_scene
    from demon_data.blendswap.proposal import propose
    from demon_data.hashing import sha256_of
    from render.blend_file import scene_triangles

    scene = open_scene(SCENE / "bedroom.blend")
    mesh, face_objects, names = scene_triangles(scene.state)
    floor = mesh.vertices[mesh.faces[face_objects == names.index("floor")].ravel()]
    proposal = propose(scene.space, scene.bounds, scene.cameras + scene.panoramic, "bedroom.blend",
                       sha256_of(SCENE / "bedroom.blend"), 1.0)  # as annotate calls it
    directory = tmp_path_factory.mktemp("bedroom") / "annotations"
    directory.mkdir()
    (directory / "bedroom.json").write_text(proposal.annotation.dumps())
    return proposal, floor[:, :2].min(0), floor[:, :2].max(0), directory


def test_camera_volumes_lie_in_the_bedroom_not_on_the_terrace(annotated):
    proposal, low, high, _ = annotated
    assert proposal.free_space.cameras == ("Camera",)  # the author's view decides
    boxes = proposal.annotation.camera_volumes
    corners = np.concatenate([box.corners() for box in boxes])[:, :2]
    assert np.all(corners >= low - 0.3) and np.all(corners <= high + 0.3)  # within the room's floor (and its walls)
    centre = np.mean([box.center for box in boxes], 0)[:2]
    assert np.all(centre > low) and np.all(centre < high)
    assert proposal.free_space.floor_area > 2.0  # room to walk


def test_a_rendered_pair_verifies_warps_and_is_exposed(annotated, tmp_path):
    out = tmp_path / "shards"
    assert main(["render-blendswap", "--scenes", str(SCENE), "--annotations", str(annotated[3]), "--n", "1",
                 "--size", "64x48", "--samples", "8", "--depth2", "--workers", "0", "--quiet", "--out", str(out)]) == 0
    assert main(["verify", str(out), "--quiet"]) == 0
    samples = list(iter_pair_samples(str(out)))
    assert len(samples) == 1
    sample = samples[0]
    assert sample.generator["exposure"]["from"] == "probes"
    median = float(np.median(linear_luminance(sample.views[0].image)))
    assert 0.04 < median < 0.5, median  # exposed to 0.18
    error, tested = warp_errors(sample)
    assert tested > 0.2 and error < 0.08, (error, tested)
