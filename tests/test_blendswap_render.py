"""render-blendswap in Blender: the .blend's triangles, rendered depth against a ray cast, warping,
bad input, annotate and check-annotations (tiny renders on a demo room)."""

import json
import shutil

import numpy as np
import pytest
import torch
from PIL import Image

from demon_data import geometry
from demon_data.annotations.format import load_annotation
from demon_data.blendswap.demo import description, rooms
from demon_data.geometry import np as geometry_np
from demon_data.cli import build_parser, main
from demon_data.commands.render_blendswap import job_params, plan_scenes
from demon_data.hashing import sha256_of
from demon_data.sample import Sample
from demon_data.scenes import raycast
from demon_data.scenes.description import Camera
from demon_data.shards.reader import decode_member, iter_pair_samples

pytest.importorskip("bpy")
pytestmark = pytest.mark.blender
KITCHEN = next(room for room in rooms() if room.name == "kitchen")


def run_cli(*argv) -> int:
    return main([str(arg) for arg in argv])


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    assert run_cli("make-demo-scenes", "--out", out, "--rooms", "kitchen", "--quiet") == 0
    return out


def _copy_scenes(scenes, tmp_path):
    target = tmp_path / "scenes"
    shutil.copytree(scenes, target)
    return target


def _params(scenes, *options):
    args = build_parser().parse_args(["render-blendswap", "--scenes", str(scenes), "--annotations",
                                      str(scenes / "annotations"), "--out", "unused", *options])
    return job_params(args, plan_scenes(args))


def _decode(record) -> Sample:
    """A record written as format 1, read as its pair."""
    return Sample.from_decoded({k: (v if k == "__key__" else decode_member(k, v)) for k, v in record.items()}).pair(2)


def test_annotation_matches_the_fresh_file(scenes):
    annotation = load_annotation(scenes / "annotations" / "kitchen.json")
    assert annotation.sha256 == sha256_of(scenes / "kitchen.blend")


def test_exported_triangles_are_the_described_room(scenes):
    from render.blend_file import open_scene, scene_triangles

    mesh, face_objects, names = scene_triangles(open_scene(scenes / "kitchen.blend"))
    reference = description(KITCHEN).world_mesh()
    assert len(mesh.faces) == len(reference.faces)
    assert np.isclose(mesh.area, reference.area, rtol=1e-5)
    np.testing.assert_allclose(mesh.bounds, reference.bounds, atol=1e-4)
    assert len(names) == len(description(KITCHEN).objects) and face_objects.max() == len(names) - 1
    # Outward normals survive the round trip: face normals agree with the description's on average.
    assert np.isclose(mesh.face_normals.sum(0), reference.face_normals.sum(0), atol=1e-3).all()


@pytest.fixture(scope="module")
def rendered(scenes):
    from demon_data.jobs.blendswap import blendswap_unit

    params = _params(scenes, "--n", "2", "--size", "64x48", "--samples", "32", "--depth2", "--seed", "3")
    result = blendswap_unit(params, 0)
    return [_decode(record) for record in result.records], result


@pytest.mark.slow
def test_unit_writes_pairs_with_counts(rendered):
    samples, result = rendered
    assert len(samples) == 2 and result.counters["pairs"] == 2
    assert samples[0].key == "blendswap-kitchen-0000a-0000b" and samples[0].metric_scale
    assert samples[0].views[0].image.shape == (48, 64, 3) and samples[0].views[0].image.std() > 5
    assert all(s.scores["visible"] >= 0.45 for s in samples)


def test_depth_equals_a_ray_cast_of_the_description(rendered):
    samples, _ = rendered
    scene = description(KITCHEN)
    caster = raycast.intersector(scene.world_mesh())
    objects = np.append(scene.face_objects(), -1)
    for sample in samples:
        for pose, depth in ((view.pose, view.depth) for view in sample.views):
            camera = Camera(pose[:, :3], pose[:, 3], sample.views[0].K, 64, 48)
            reference = raycast.cast(caster, camera)
            ids = np.pad(objects[reference.triangle], 1, mode="edge")
            interior = np.ones((48, 64), bool)
            for dy in range(3):
                for dx in range(3):
                    interior &= ids[dy:dy + 48, dx:dx + 64] == objects[reference.triangle]
            hit = interior & np.isfinite(reference.depth)
            assert hit.mean() > 0.4
            relative = np.abs(depth[hit] - reference.depth[hit]) / reference.depth[hit]
            assert np.median(relative) < 1e-4 and np.percentile(relative, 95) < 1e-3
            assert np.array_equal(np.isinf(depth[interior]), np.isinf(reference.depth[interior]))


def _assert_image2_warps_into_view1(sample):
    k, r, t = (torch.as_tensor(np.asarray(a, np.float64))[None] for a in (sample.views[0].K, *sample.motion()))
    depth1, depth2 = (torch.as_tensor(view.depth.astype(np.float64))[None] for view in sample.views)
    image1 = torch.as_tensor(sample.views[0].image / 255.0).permute(2, 0, 1)[None]
    image2 = torch.as_tensor(sample.views[1].image / 255.0).permute(2, 0, 1)[None]
    flow = geometry.depth_to_flow(depth1, k, r, t)
    mask = geometry.visibility_mask(depth1, k, r, t, (48, 64), margin=1.0, depth2=depth2)  # not occluded
    assert mask.float().mean() > 0.2
    warped = geometry.warp(image2, flow)
    error = (image1 - warped).abs().mean(1)[mask]
    assert float(error.median()) < 0.06, float(error.median())
    # The same pixels against a wrong motion differ clearly more (the proof can fail).
    wrong = geometry.warp(image2, geometry.depth_to_flow(depth1, k, r, t * 1.5 + 0.05))
    assert float((image1 - wrong).abs().mean(1)[mask].median()) > 1.5 * float(error.median())


def test_image2_warped_with_ground_truth_matches_image1(rendered):
    samples, _ = rendered
    for sample in samples:
        _assert_image2_warps_into_view1(sample)


@pytest.mark.slow
def test_every_source_view_of_three_warps_into_the_key_view(scenes):
    from demon_data.jobs.blendswap import blendswap_unit
    from demon_data.sample import Sample

    params = _params(scenes, "--n", "1", "--size", "64x48", "--samples", "32", "--views", "3", "--depth-all",
                     "--seed", "3")
    result = blendswap_unit(params, 0)
    assert result.counters["samples"] == 1
    sample = Sample.from_decoded({k: (v if k == "__key__" else decode_member(k, v))
                                 for k, v in result.records[0].items()})
    assert sample.key == "blendswap-kitchen-0000a-0000b-0000c" and len(sample.views) == 3
    for pair in sample.pairs():
        assert pair.scores["visible"] >= 0.45
        _assert_image2_warps_into_view1(pair)


def test_bad_inputs_are_one_line_errors(scenes, tmp_path, capsys):
    base = ["render-blendswap", "--n", "1", "--size", "64x48", "--samples", "1", "--workers", "0", "--quiet"]
    broken = _copy_scenes(scenes, tmp_path / "sha")
    (broken / "kitchen.blend").write_bytes((broken / "kitchen.blend").read_bytes() + b"\0")
    assert run_cli(*base, "--scenes", broken, "--annotations", broken / "annotations", "--out", tmp_path / "x1") == 2
    assert "scene.sha256" in capsys.readouterr().err

    corrupt = _copy_scenes(scenes, tmp_path / "corrupt")
    (corrupt / "kitchen.blend").write_bytes(b"garbage")
    notes = json.loads((corrupt / "annotations" / "kitchen.json").read_text())
    notes["scene"]["sha256"] = sha256_of(corrupt / "kitchen.blend")
    (corrupt / "annotations" / "kitchen.json").write_text(json.dumps(notes))
    assert run_cli(*base, "--scenes", corrupt, "--annotations", corrupt / "annotations", "--out", tmp_path / "x2") == 2
    err = capsys.readouterr().err
    assert "kitchen.blend: not a .blend file" in err and len(err.strip().splitlines()) == 1

    missing = _copy_scenes(scenes, tmp_path / "missing")
    notes = json.loads((missing / "annotations" / "kitchen.json").read_text())
    del notes["look_at_volumes"]
    (missing / "annotations" / "kitchen.json").write_text(json.dumps(notes))
    assert run_cli(*base, "--scenes", missing, "--annotations", missing / "annotations", "--out", tmp_path / "x3") == 2
    assert "kitchen.json: look_at_volumes: missing" in capsys.readouterr().err


@pytest.mark.slow
def test_multi_scene_run_skips_and_counts_bad_scenes(scenes, tmp_path, capsys):
    mixed = _copy_scenes(scenes, tmp_path / "mixed")
    notes = json.loads((mixed / "annotations" / "kitchen.json").read_text())
    outside = dict(notes, name="far_away")
    outside["look_at_volumes"] = [{"center": [500.0, 0.0, 1.0], "size": [1.0, 1.0, 1.0]}]
    (mixed / "annotations" / "far_away.json").write_text(json.dumps(outside))
    (mixed / "annotations" / "typo.json").write_text(json.dumps(dict(notes, name="typo", camera_volume=[])))
    out = tmp_path / "shards"
    status = run_cli("render-blendswap", "--scenes", mixed, "--annotations", mixed / "annotations", "--out", out,
                     "--n", "2", "--size", "64x48", "--samples", "1", "--no-denoise", "--workers", "0", "--quiet")
    printed = capsys.readouterr().out
    assert status == 0
    assert "skipped: " in printed and "typo.json: (top level): unknown field 'camera_volume'" in printed
    assert "blocks skipped: look at outside scene 1" in printed
    far_away = mixed / "annotations" / "far_away.json"
    assert f"skipped 1 block: look at outside scene (first: {far_away}: look_at_volumes[0]: reaches outside" in printed
    samples = list(iter_pair_samples(str(out)))
    assert [s.scene for s in samples] == ["kitchen"]  # far_away's block is an empty, recorded skip


def test_a_scene_that_does_not_open_is_named_once_and_alone_is_an_error(scenes, tmp_path, capsys):
    broken = _copy_scenes(scenes, tmp_path / "broken")
    blend = broken / "kitchen.blend"
    blend.write_bytes(blend.read_bytes()[:4096])  # the header still says BLENDER
    notes = json.loads((broken / "annotations" / "kitchen.json").read_text())
    notes["scene"]["sha256"] = sha256_of(blend)
    (broken / "annotations" / "kitchen.json").write_text(json.dumps(notes))
    argv = ["render-blendswap", "--scenes", broken, "--annotations", broken / "annotations", "--n", "3",
            "--pairs-per-unit", "1", "--size", "64x48", "--samples", "1", "--workers", "0", "--quiet"]
    status = run_cli(*argv, "--out", tmp_path / "o")
    printed, err = capsys.readouterr()
    assert status == 2, err
    first = f"{blend}: Blender cannot open it"
    assert err.strip().splitlines()[-1].startswith(
        f"demon-data: error: {broken}: nothing usable (all 3 blocks skipped); most common: 3 blocks: unreadable blend "
        f"(first: {first}")
    assert f"skipped 3 blocks: unreadable blend (first: {first}" in printed
    manifest = json.loads((tmp_path / "o" / "manifest.json").read_text())
    (message,) = manifest["skip_examples"]["blocks skipped: unreadable blend"]  # one file, named once
    assert message.startswith(first)
    # A task of a job array sees only its share: nothing usable there is no error.
    assert run_cli(*argv, "--out", tmp_path / "task", "--task-index", "0", "--num-tasks", "2") == 0


@pytest.mark.slow
def test_annotate_writes_a_valid_annotation_and_preview(scenes, tmp_path):
    out = tmp_path / "notes" / "kitchen.json"
    assert run_cli("annotate", scenes / "kitchen.blend", "--out", out, "--preview-pairs", "1", "--samples", "2") == 0
    annotation = load_annotation(out)
    assert annotation.sha256 == sha256_of(scenes / "kitchen.blend") and annotation.scene_file == "kitchen.blend"
    preview = Image.open(out.with_suffix(".png"))
    assert preview.width > 2 * preview.height * 0.9  # top view and rendered view side by side
    assert run_cli("annotate", scenes / "kitchen.blend", "--out", out) == 2  # never overwrites adjustments silently
    check = _copy_scenes(scenes, tmp_path / "check")
    shutil.copy(out, check / "annotations" / "kitchen.json")
    assert run_cli("check-annotations", check / "annotations", "--scenes", check, "--samples", "1", "--pairs", "1",
                   "--quiet") == 0
    assert (check / "annotations" / "previews" / "kitchen.png").is_file()


def test_check_annotations_reports_problems(scenes, tmp_path, capsys):
    check = _copy_scenes(scenes, tmp_path / "check")
    notes = json.loads((check / "annotations" / "kitchen.json").read_text())
    notes["camera_volumes"] = [{"center": [KITCHEN.offset[0], KITCHEN.offset[1], -0.06], "size": [1.0, 1.0, 0.05]}]
    (check / "annotations" / "kitchen.json").write_text(json.dumps(notes))
    assert run_cli("check-annotations", check / "annotations", "--scenes", check, "--no-previews", "--quiet") == 1
    assert "camera_volumes[0]: entirely inside geometry" in capsys.readouterr().out


@pytest.mark.slow
def test_make_render_verify_end_to_end(tmp_path, capsys):
    scenes, out = tmp_path / "S", tmp_path / "X"
    assert run_cli("make-demo-scenes", "--out", scenes, "--quiet") == 0
    command = ["render-blendswap", "--scenes", scenes, "--annotations", scenes / "annotations", "--n", "6",
               "--out", out, "--size", "64x48", "--samples", "4", "--pairs-per-unit", "2", "--samples-per-shard", "2",
               "--workers", "2", "--quiet"]
    assert run_cli(*command) == 0
    assert run_cli("verify", out, "--quiet") == 0
    capsys.readouterr()
    assert run_cli(*command) == 0  # a rerun resumes: every shard is complete already
    assert "0 new shards (3 already complete)" in capsys.readouterr().out
    samples = list(iter_pair_samples(str(out)))
    assert len(samples) == 6 and {s.scene for s in samples} == {room.name for room in rooms()}
    assert len({s.key for s in samples}) == 6


@pytest.mark.slow
def test_light_and_exposure_overrides_change_the_image(scenes):
    from demon_data.annotations.format import Overrides
    from demon_data.blendswap.opened_scene import open_scene, render_view, sample_preview_pairs
    from render.render_settings import RenderSettings

    annotation = load_annotation(scenes / "annotations" / "kitchen.json")
    settings = RenderSettings(samples=4)
    brightness = {}
    for label, overrides in (("plain", Overrides()), ("exposure", Overrides(exposure=1.0)),
                             ("dim", Overrides(light_scale=0.25, world_scale=0.25))):
        scene = open_scene(scenes / "kitchen.blend")  # fresh: overrides multiply the file's values
        pairs, _ = sample_preview_pairs(scene, annotation, 1, seed=1)
        camera = Camera(pairs[0].camera1.R, pairs[0].camera1.t, geometry_np.demon_intrinsics(64, 48), 64, 48)
        brightness[label] = float(render_view(scene.state, camera, settings, overrides).mean())
    assert brightness["exposure"] > 1.15 * brightness["plain"]
    assert brightness["plain"] > 1.15 * brightness["dim"]
