"""The render-scenes11 command: shards, manifest, determinism, resume and input errors."""

import hashlib
import json
import pkgutil

import numpy as np
import pytest

from demon_data import commands
from demon_data.cli import main
from demon_data.geometry import np as geometry
from demon_data.shards.reader import iter_pair_samples

pytest.importorskip("bpy")
pytestmark = pytest.mark.blender

TINY = ["--size", "64x48", "--samples", "1", "--pairs-per-scene", "2", "--samples-per-shard", "2", "--quiet"]


def _run(out, *options):
    return main(["render-scenes11", "--out", str(out), *options])


def _shards(out):
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["complete"]
    return {shard["file"]: shard["sha256"] for shard in manifest["shards"]}, manifest


def test_tiny_run_writes_samples_and_resumes(tmp_path):
    out = tmp_path / "a"
    assert _run(out, "--n", "3", "--seed", "2", "--workers", "0", "--depth2", *TINY) == 0
    shards, manifest = _shards(out)
    assert sorted(shards) == ["scenes11-train-000000.tar", "scenes11-train-000001.tar"]
    assert manifest["job"]["params"]["cameras"]["rotation_mean"] == 3.3  # distributions are recorded
    assert manifest["counters"]["pairs"] == 3 and manifest["counters"]["scenes"] == 2
    samples = list(iter_pair_samples(str(out)))
    assert [s.key for s in samples] == ["scenes11-000000-00a-00b", "scenes11-000000-01a-01b", "scenes11-000001-00a-00b"]
    for sample in samples:
        assert sample.views[0].image.shape == (48, 64, 3) and sample.views[0].depth.shape == (48, 64)
        np.testing.assert_allclose(sample.views[0].K, geometry.demon_intrinsics(64, 48))
        (r1, t1), (r2, t2) = ((view.pose[:, :3], view.pose[:, 3]) for view in sample.views)
        r12, t12 = geometry.relative_motion(r1, t1, r2, t2)
        np.testing.assert_allclose(sample.motion().R, r12, atol=1e-12)
        np.testing.assert_allclose(sample.motion().t, t12, atol=1e-12)
        finite = np.isfinite(sample.views[0].depth)
        assert finite.mean() > 0.5 and (sample.views[0].depth[finite] > 0).all()
        assert sample.views[1].depth is not None and sample.generator["seed"] == 2
        assert sample.scores["visible"] >= 0.5  # occlusion tested, at the output size
    # Remove one shard: a rerun writes exactly it again, byte for byte.
    (out / "scenes11-train-000001.tar").unlink()
    assert _run(out, "--n", "3", "--seed", "2", "--workers", "0", "--depth2", *TINY) == 0
    assert _shards(out)[0] == shards


def test_test_split_draws_other_scenes_one_pair_each(tmp_path):
    from demon_data.cli import build_parser
    from demon_data.commands.render_scenes11 import job_params
    from demon_data.jobs.scenes11 import sample_unit

    def params(*split):
        return job_params(build_parser().parse_args(["render-scenes11", "--n", "2", "--out", "x", "--size", "64x48", *split]))

    train, test = params(), params("--split", "test")
    assert train.samples_per_scene == 12 and test.samples_per_scene == 1
    for unit in range(2):
        train_scene, test_scene = sample_unit(train, unit)[0], sample_unit(test, unit)[0]
        assert not np.allclose(train_scene.sun.direction, test_scene.sun.direction)
    out = tmp_path / "test"
    assert _run(out, "--n", "2", "--split", "test", "--workers", "0", "--size", "64x48", "--samples", "1", "--quiet") == 0
    shards, manifest = _shards(out)
    assert sorted(shards) == ["scenes11-test-000000.tar"]
    assert manifest["job"]["params"]["split"] == "test" and manifest["job"]["params"]["seed_stream"] == [1]
    assert [s.scene for s in iter_pair_samples(str(out))] == ["000000", "000001"]


def test_assets_and_image_textures_render(tmp_path):
    import trimesh
    from PIL import Image

    assets = tmp_path / "shapenet" / "02691156" / "plane1" / "models"
    assets.mkdir(parents=True)
    trimesh.creation.annulus(0.3, 1.0, 0.4).export(assets / "model_normalized.obj")
    textures = tmp_path / "textures"
    textures.mkdir()
    checker = (np.indices((32, 32)).sum(0) // 8 % 2 * 200 + 30).astype(np.uint8)
    Image.fromarray(np.stack([checker, checker[::-1], checker.T], -1)).save(textures / "checker.png")
    out = tmp_path / "assets"
    assert _run(out, "--n", "2", "--assets", str(tmp_path / "shapenet"), "--textures", str(textures),
                "--asset-fraction", "1", "--image-fraction", "1", "--workers", "0", *TINY) == 0
    samples = list(iter_pair_samples(str(out)))
    assert len(samples) == 2 and all(s.views[0].image.std() > 5 for s in samples)
    scene = samples[0].generator["scene"]
    assert all(name.endswith("02691156-plane1") for name in scene["objects"][1:])


def _hue_shares(samples):
    """Shares of magenta and of green pixels over both images of all samples."""
    pixels = np.concatenate([np.stack([view.image for view in s.views]).reshape(-1, 3) for s in samples]).astype(float) + 1
    r, g, b = pixels.T
    return float(((r > 1.6 * g) & (b > 1.6 * g)).mean()), float(((g > 1.6 * r) & (g > 1.6 * b)).mean())


def test_an_obj_with_its_own_texture_renders_in_that_texture_and_a_broken_asset_is_counted(tmp_path):
    import trimesh
    from PIL import Image

    shares = {}
    for name, colour in (("magenta", (230, 20, 200)), ("green", (30, 210, 40))):
        assets = tmp_path / name
        assets.mkdir()
        box = trimesh.creation.box((1.0, 1.0, 1.0))
        uv = np.random.default_rng(0).uniform(size=(len(box.vertices), 2))
        texture = Image.fromarray(np.full((8, 8, 3), colour, np.uint8))
        trimesh.Trimesh(box.vertices, box.faces, visual=trimesh.visual.TextureVisuals(uv=uv, image=texture),
                        process=False).export(assets / "box.obj")  # with box.mtl and its map_Kd image
        (assets / "broken.obj").write_text("v 0 0\nf 1 2 3\n")
        out = tmp_path / f"out-{name}"
        assert _run(out, "--n", "2", "--seed", "1", "--assets", str(assets), "--asset-fraction", "1", "--samples", "4",
                    "--size", "64x48", "--pairs-per-scene", "2", "--workers", "0", "--quiet") == 0
        shares[name] = _hue_shares(list(iter_pair_samples(str(out))))
        assert _shards(out)[1]["counters"]["assets_skipped"] > 0
    (magenta_in_magenta, green_in_magenta), (magenta_in_green, green_in_green) = shares["magenta"], shares["green"]
    assert magenta_in_magenta > magenta_in_green + 0.05, shares
    assert green_in_green > green_in_magenta + 0.05, shares


def test_bad_inputs_exit_with_one_line(tmp_path, capsys):
    assert _run(tmp_path / "x", "--n", "2", "--assets", str(tmp_path / "missing"), *TINY) == 2
    assert "missing" in capsys.readouterr().err
    assert _run(tmp_path / "x", "--n", "2", "--engine", "workbench", "--normals", *TINY) == 2
    assert "normal" in capsys.readouterr().err
    # An empty range is an error before any work, not a failure of every scene.
    assert _run(tmp_path / "x", "--n", "2", "--objects-min", "5", "--objects-max", "2", *TINY) == 2
    assert capsys.readouterr().err.strip() == "demon-data: error: bad scene option: objects_min 5 is above objects_max 2"
    assert _run(tmp_path / "x", "--n", "2", "--distance-min", "9", *TINY) == 2
    assert "distance_min 9.0 is above distance_max 8.0" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def _tar_hashes(out):
    return {path.name: hashlib.sha256(path.read_bytes()).hexdigest() for path in sorted(out.glob("*.tar"))}


@pytest.mark.slow
def test_worker_and_task_counts_do_not_change_the_output(tmp_path):
    assert _run(tmp_path / "inline", "--n", "4", "--seed", "4", "--workers", "0", *TINY) == 0
    assert _run(tmp_path / "pool", "--n", "4", "--seed", "4", "--workers", "2", *TINY) == 0
    for task in ("0", "1"):
        assert _run(tmp_path / "tasks", "--n", "4", "--seed", "4", "--workers", "0", "--num-tasks", "2",
                    "--task-index", task, *TINY) == 0
    expected = _tar_hashes(tmp_path / "inline")
    assert len(expected) == 2
    assert _tar_hashes(tmp_path / "pool") == expected
    assert _tar_hashes(tmp_path / "tasks") == expected


@pytest.mark.slow
def test_end_to_end_256x192(tmp_path):
    out = tmp_path / "e2e"
    status = _run(out, "--n", "2", "--seed", "3", "--pairs-per-scene", "1", "--samples", "8", "--normals",
                  "--workers", "2", "--quiet")  # one scene for each of the two workers
    assert status == 0
    samples = list(iter_pair_samples(str(out)))
    assert len(samples) == 2
    for sample in samples:
        assert sample.views[0].image.shape == (192, 256, 3) and sample.views[0].normals.shape == (192, 256, 3)
        assert 20 < sample.views[0].image.mean() < 235 and sample.views[0].image.std() > 10
        norms = np.linalg.norm(sample.views[0].normals, axis=-1)
        np.testing.assert_allclose(norms[np.isfinite(sample.views[0].depth)], 1, atol=1e-3)
    if any(m.name == "verify" for m in pkgutil.iter_modules(commands.__path__)):
        assert main(["verify", str(out)]) == 0


def _gradient_energy(samples):
    """Mean magnitude of the grey-level image gradient over both images of all samples, on
    2 x 2 block means (so that path-tracing noise adds little)."""
    values = []
    for sample in samples:
        for image in (sample.views[0].image, sample.views[1].image):
            height, width = (n // 2 * 2 for n in image.shape[:2])
            grey = image[:height, :width].astype(np.float64).mean(-1).reshape(height // 2, 2, width // 2, 2).mean((1, 3))
            values.append(np.hypot(np.diff(grey / 255, axis=1)[:-1], np.diff(grey / 255, axis=0)[:, :-1]).mean())
    return float(np.mean(values))


@pytest.mark.slow
def test_workbench_images_carry_the_texture_of_cycles_images(tmp_path):
    common = ["--n", "2", "--pairs-per-scene", "2", "--seed", "9", "--workers", "0", "--quiet"]  # 256 x 192
    energy = {}
    for name, options in (("cycles", ["--samples", "16"]), ("workbench", ["--engine", "workbench"]),
                          ("flat", ["--engine", "workbench", "--workbench-texture-size", "0"])):
        assert _run(tmp_path / name, *common, *options) == 0
        energy[name] = _gradient_energy(iter_pair_samples(str(tmp_path / name)))
    assert 0.5 < energy["workbench"] / energy["cycles"] < 2, energy
    assert energy["flat"] < 0.5 * energy["cycles"], energy  # one colour per object: --workbench-texture-size 0
