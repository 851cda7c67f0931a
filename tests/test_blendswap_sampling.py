"""Camera pairs from annotated volumes, on the demo rooms' triangles (trimesh only, no Blender)."""

import dataclasses

import numpy as np
import pytest
import trimesh

from demon_data.annotations.format import Annotation, Box
from demon_data.blendswap.demo import annotation, description, rooms
from demon_data.blendswap.sampling import PairOptions, PairSampler
from demon_data.blendswap.space import SceneSpace
from demon_data.blendswap.volumes import Region
from demon_data.geometry import np as geometry
from demon_data.scenes import raycast


@pytest.fixture(scope="module")
def kitchen():
    room = rooms()[1]
    return SceneSpace(description(room).world_mesh()), annotation(room)


@pytest.fixture(scope="module")
def pairs(kitchen):
    space, notes = kitchen
    sampler = PairSampler(space, notes, 64, 48)
    return sampler.sample_pairs(np.random.default_rng(3), 24), sampler


def _centre(camera):
    return geometry.camera_center(np.asarray(camera.R), np.asarray(camera.t))


@pytest.mark.slow
def test_region_is_uniform_over_the_union_without_exclusions():
    a, b = Box((0, 0, 0), (2, 2, 2)), Box((1, 0, 0), (2, 2, 2))  # overlap x in [0, 1]: 4 of 12 units
    hole = Box((-0.5, 0, 0), (0.4, 0.4, 0.4))
    region = Region((a, b), (hole,))
    rng = np.random.default_rng(1)
    points = np.array([region.sample(rng) for _ in range(6000)])
    assert region.contains(points).all()
    assert not hole.contains(points).any()
    overlap = ((points[:, 0] >= 0) & (points[:, 0] <= 1)).mean()
    assert abs(overlap - 4 / (12 - 0.064)) < 0.03  # counted once, not twice (that would be 8/16)


@pytest.mark.slow
def test_cameras_and_targets_lie_in_their_volumes(pairs, kitchen):
    found, _ = pairs
    _, notes = kitchen
    assert len(found) == 24
    cameras, targets = Region(notes.camera_volumes), Region(notes.look_at_volumes)
    for pair in found:
        assert cameras.contains(np.stack([_centre(pair.camera1), _centre(pair.camera2)])).all()
        assert targets.contains(pair.target).all()


def test_noise_is_uniform_and_grows_with_distance(pairs):
    found, sampler = pairs
    factor = sampler.noise_factor
    scaled, distances, offsets = [], [], []
    for pair in found:
        for camera, aim in zip((pair.camera1, pair.camera2), pair.aims):
            centre = _centre(camera)
            distance = np.linalg.norm(pair.target - centre)
            # The camera looks exactly at its aim: the optical axis (third row of R) points there.
            axis = np.asarray(camera.R)[2]
            assert np.allclose(axis, (aim - centre) / np.linalg.norm(aim - centre), atol=1e-9)
            offset = aim - pair.target
            assert np.all(np.abs(offset) <= factor * distance + 1e-12)
            scaled.append(offset / (factor * distance))
            distances.append(distance)
            offsets.append(np.abs(offset).max())
    scaled = np.concatenate(scaled)
    assert abs(np.abs(scaled).mean() - 0.5) < 0.1  # uniform in [-1, 1] per component
    assert np.corrcoef(distances, offsets)[0, 1] > 0.2


def test_pairs_pass_the_checks_at_another_resolution(pairs, kitchen):
    found, _ = pairs
    space, _ = kitchen
    for pair in found:
        for camera in (pair.camera1, pair.camera2):
            assert space.clearance(_centre(camera))[0] >= PairOptions.clearance
        view1 = raycast.cast(space.caster, pair.camera1, 128, 96)
        k = geometry.demon_intrinsics(128, 96)
        r12, t12 = geometry.relative_motion(pair.camera1.R, pair.camera1.t, pair.camera2.R, pair.camera2.t)
        assert geometry.visible_fraction(view1.depth, k, r12, t12, (96, 128)) > 0.45
        assert abs(pair.rotation_deg - np.degrees(geometry.rotation_angle(r12))) < 1e-9


def test_same_seed_same_cameras(kitchen):
    space, notes = kitchen
    draws = []
    for seed in (5, 5, 6):
        pair = PairSampler(space, notes, 64, 48).sample_pair(np.random.default_rng(seed))
        draws.append(np.concatenate([pair.camera1.t, pair.camera2.t, pair.target]))
    assert np.array_equal(draws[0], draws[1])
    assert not np.allclose(draws[0], draws[2])


@pytest.mark.parametrize("flip", [False, True])
def test_cameras_inside_geometry_are_rejected(flip):
    """A camera volume drawn inside a closed block, whichever way the block's normals point: the block's
    inside is clear but shows nothing of the look-at volume outside it, so no camera stands there."""
    block = trimesh.creation.box((4, 4, 4))
    if flip:
        block.invert()
    floor = trimesh.Trimesh([[-20, -20, -2], [20, -20, -2], [20, 20, -2], [-20, 20, -2]], [[0, 1, 2], [0, 2, 3]])
    space = SceneSpace(trimesh.util.concatenate([block, floor]))
    inside = Annotation("x.blend", None, 1.0, (Box((0, 0, 0), (2, 2, 2)),), (Box((6, 0, 0), (1, 1, 1)),))
    sampler = PairSampler(space, inside, 64, 48, PairOptions(clearance=0.0, max_attempts=60))
    assert sampler.sample_pair(np.random.default_rng(0)) is None
    assert sampler.rejections["not_free"] > 0
    assert set(sampler.rejections) <= {"not_free", "vertical", "near_target", "camera_excluded", "target_excluded"}


def test_override_noise_factor_wins(kitchen):
    space, notes = kitchen
    custom = dataclasses.replace(notes, overrides=dataclasses.replace(notes.overrides, noise_factor=0.0))
    pair = PairSampler(space, custom, 64, 48).sample_pair(np.random.default_rng(2))
    assert np.array_equal(pair.aims[0], pair.target) and np.array_equal(pair.aims[1], pair.target)


@pytest.mark.slow
def test_angle_distribution_near_table1():
    """Over the three demo rooms the defaults land near the paper's Blendswap row (check resolution)."""
    rotation, triangulation = [], []
    for index, room in enumerate(rooms()):
        sampler = PairSampler(SceneSpace(description(room).world_mesh()), annotation(room), 64, 48)
        for pair in sampler.sample_pairs(np.random.default_rng(index), 40):
            rotation.append(pair.rotation_deg)
            triangulation.append(pair.triangulation_deg)
    assert 18 < np.mean(rotation) < 32 and 10 < np.std(rotation) < 22  # paper 23.1 / 17.1
    assert 15 < np.mean(triangulation) < 25 and 7 < np.std(triangulation) < 18  # paper 20.1 / 13.6


@pytest.mark.slow
def test_n_view_samples_share_the_key_camera_and_target_and_keep_sources_apart(kitchen):
    space, notes = kitchen
    sampler = PairSampler(space, notes, 64, 48)
    samples = sampler.sample_views(np.random.default_rng(4), 3, 4, 0.25)
    assert len(samples) == 3
    for group in samples:
        assert len(group) == 3
        key = group[0].camera1
        assert all(pair.camera1 is key and np.array_equal(pair.target, group[0].target) for pair in group)
        assert all(pair.visible >= PairOptions.min_visible for pair in group)
        centres = [_centre(pair.camera2) for pair in group]
        for a in range(3):
            for b in range(a + 1, 3):
                shorter = min(np.linalg.norm(centres[a] - _centre(key)), np.linalg.norm(centres[b] - _centre(key)))
                assert np.linalg.norm(centres[a] - centres[b]) >= 0.25 * shorter
