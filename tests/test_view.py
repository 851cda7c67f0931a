"""``demon-data view``: the Rerun recording read back with Rerun's own reader holds every
camera of the set with the sample's pose and K (to float32, Rerun's precision), the links of
each sample, and each decision line; filters, limits and bad input as the command says."""

import json

import numpy as np
import pytest

from conftest import run_cli
from demon_data.sample import sanitize_key
from demon_data.shards.reader import iter_samples

rerun_chunk = pytest.importorskip("rerun.chunk", reason="Rerun is an optional extra: pip install 'demon-data[view]'")


@pytest.fixture(scope="module")
def views3(tmp_path_factory):
    """6 synth samples of 3 views at 64x48, 2 scenes, with the decisions file."""
    root = tmp_path_factory.mktemp("view")
    assert run_cli("synth", "--n", 6, "--views", 3, "--size", "64x48", "--seed", 3, "--out", root / "set",
                   "--decisions", root / "decisions.jsonl", "--workers", 0, "--quiet") == 0
    return root


def components(path):
    """``{entity: {component: [rows]}, "timelines": names}`` of a recording."""
    store = rerun_chunk.RrdReader(path).stream().collect()
    found: dict = {}
    for chunk in store.stream().to_chunks():
        batch = chunk.to_record_batch()
        found.setdefault(chunk.entity_path, {}).setdefault("timelines", set()).update(chunk.timeline_names)
        for name in batch.schema.names:
            if ":" in name:
                rows = [row for row in batch.column(name).to_pylist() if row is not None]
                found.setdefault(chunk.entity_path, {}).setdefault(name, []).extend(rows)
    return found


def column_major(values) -> np.ndarray:
    return np.asarray(values, np.float32).reshape(3, 3).T


def test_every_camera_has_its_samples_pose_and_K_to_the_float(views3, capsys):
    out = views3 / "set.rrd"
    assert run_cli("view", views3 / "set", "--out", out, "--quiet") == 0
    assert "6 samples in 2 scenes, 18 cameras" in capsys.readouterr().out
    found = components(out)
    for sample in iter_samples(views3 / "set"):
        world = sanitize_key(f"{sample.source}-{sample.scene}")
        for view in sample.views:
            entity = found[f"/{world}/cameras/{sanitize_key(view.frame)}"]
            (rotation,), (translation,) = entity["Transform3D:mat3x3"], entity["Transform3D:translation"]
            assert np.array_equal(column_major(rotation[0]), view.R.T.astype(np.float32))
            assert np.array_equal(np.float32(translation[0]), (-view.R.T @ view.t).astype(np.float32))
            (K,) = entity["Pinhole:image_from_camera"]
            assert np.array_equal(column_major(K[0]), view.K.astype(np.float32))
            assert entity["Pinhole:resolution"] == [[[64.0, 48.0]]]
            assert f"/{world}/cameras/{sanitize_key(view.frame)}/image" in found
            assert (f"/{world}/cameras/{sanitize_key(view.frame)}/depth" in found) == (view.depth is not None)
        links = found[f"/{world}/samples/{sanitize_key(sample.key)}"]["LineStrips3D:strips"]
        assert len(links[0]) == 2  # the key camera to each of the 2 source cameras
        scores = json.loads(found[f"/{world}/samples/{sanitize_key(sample.key)}/scores"]["TextDocument:text"][0][0])
        assert scores[sample.views[1].frame] == json.loads(json.dumps(sample.views[1].scores))


def test_points_lie_on_the_views_depth(views3):
    """A lifted point projects back into its view at the depth stored there."""
    out = views3 / "points.rrd"
    assert run_cli("view", views3 / "set", "--out", out, "--quiet", "--max-samples", 1, "--points", 50) == 0
    found = components(out)
    sample = next(iter_samples(views3 / "set"))
    view = sample.key_view
    world = sanitize_key(f"{sample.source}-{sample.scene}")
    (points,) = found[f"/{world}/points/{sanitize_key(view.frame)}"]["Points3D:positions"]
    camera = np.asarray(points, np.float64) @ view.R.T + view.t
    pixels = camera @ view.K.T
    x, y = (pixels[:, :2] / pixels[:, 2:]).T
    assert 0 < len(points) <= 50
    assert np.allclose(view.depth[np.floor(y).astype(int), np.floor(x).astype(int)], camera[:, 2], rtol=1e-5)


def test_decisions_are_logged_and_a_rejected_pair_is_drawn_between_its_cameras(views3, capsys):
    sample = next(iter_samples(views3 / "set"))
    first, second = (view.frame for view in sample.views[:2])
    lines = views3 / "with-rejected.jsonl"
    written = (views3 / "decisions.jsonl").read_text().splitlines()
    rejected = {"schema": 1, "unit": 0, "source": sample.source, "scene": sample.scene, "frames": [first, second],
                "index": [0, 1], "decision": "rejected", "reason": "visibility", "measurements": {}}
    lines.write_text("\n".join([*written, json.dumps(rejected)]) + "\n")
    out = views3 / "decisions.rrd"
    assert run_cli("view", views3 / "set", "--out", out, "--decisions", lines, "--quiet") == 0
    was_rejected = sum(json.loads(line)["decision"] == "rejected" for line in written)
    assert f"{len(written) + 1} decisions ({was_rejected + 1} rejected, {len(written) + 1} drawn" in capsys.readouterr().out
    found = components(out)
    world = sanitize_key(f"{sample.source}-{sample.scene}")
    texts = [text for entity, values in found.items() if entity.endswith("/decisions")
             for text in values["TextLog:text"]]
    assert len(texts) == len(written) + 1
    assert [f"rejected: visibility (pair {[first, second]})"] in texts  # measured nothing: no measurements
    (drawn,) = [values for entity, values in found.items()
                if entity == f"/{world}/decisions/rejected/{len(written):07d}"]
    centres = [-view.R.T @ view.t for view in sample.views[:2]]
    assert np.array_equal(np.float32(drawn["LineStrips3D:strips"][0][0]), np.float32(centres))
    assert "frame" in drawn["timelines"]  # a recording's candidate is on the time line of its frames


def test_scene_filter_and_limit(views3, capsys):
    samples = list(iter_samples(views3 / "set"))
    scene = samples[-1].scene
    in_scene = [sample for sample in samples if sample.scene == scene]
    out = views3 / "one-scene.rrd"
    assert run_cli("view", views3 / "set", "--out", out, "--scene", scene, "--quiet") == 0
    assert f"{len(in_scene)} samples in 1 scene" in capsys.readouterr().out
    assert all(f"-{scene}" in entity.split("/")[1] for entity in components(out) if entity.count("/") > 1)
    assert run_cli("view", views3 / "set", "--out", out, "--max-samples", 2, "--quiet") == 0
    cameras = {view.frame for sample in samples[:2] for view in sample.views}
    assert f"2 samples in 1 scene, {len(cameras)} cameras" in capsys.readouterr().out


def test_bad_input_is_one_line_and_leaves_no_recording(views3, capsys, monkeypatch):
    out = views3 / "bad.rrd"
    assert run_cli("view", views3 / "set", "--out", views3 / "bad.png") == 2
    assert "bad.png: a Rerun recording is an .rrd file" in capsys.readouterr().err
    assert run_cli("view", views3 / "set", "--out", out, "--scene", "nothing-*", "--quiet") == 2
    assert "no samples of a scene matching nothing-*" in capsys.readouterr().err
    assert run_cli("view", views3 / "set", "--out", out, "--decisions", views3 / "none.jsonl", "--quiet") == 2
    assert "none.jsonl: no such decisions file" in capsys.readouterr().err
    assert not list(views3.glob("bad.rrd*"))
    monkeypatch.setitem(__import__("sys").modules, "rerun", None)
    assert run_cli("view", views3 / "set", "--out", out) == 2
    assert "needs Rerun, which is not installed here: pip install 'demon-data[view]'" in capsys.readouterr().err


def test_a_sample_without_motion_is_drawn_in_a_space_of_its_own(tmp_path):
    import rerun

    from demon_data.inspection.rerun_view import SetRecording
    from demon_data.sample import Sample, View

    K = np.array([[50.0, 0, 16], [0, 50, 12], [0, 0, 1]])
    image, depth = np.zeros((24, 32, 3), np.uint8), np.full((24, 32), 2.0, np.float32)
    sample = Sample(views=[View(image, K, "a", depth=depth), View(image, K, "b")], source="video", scene="s",
                    motion_known=False)
    stream = rerun.RecordingStream("test")
    stream.save(str(tmp_path / "unposed.rrd"))
    recording = SetRecording(rerun, stream, points_per_view=10, jpeg_quality=None)
    recording.log_sample(0, sample)
    stream.flush()
    stream.disconnect()
    found = components(tmp_path / "unposed.rrd")
    root = f"/video-s/unposed/{sanitize_key(sample.key)}"
    assert {f"{root}/a", f"{root}/b", f"{root}/a/depth"} <= set(found)
    assert not any(entity.startswith("/video-s/cameras") or "/points/" in entity for entity in found)
    assert recording.summary.cameras == 2 and recording.summary.points == 0
