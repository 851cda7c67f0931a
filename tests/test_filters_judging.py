"""When the pose check can judge a pair: the measurements against hand computations, and the
synthetic sensor videos (rolling shutter, blur, depth noise) against single-pose renderings."""

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from demon_data import geometry
from demon_data.pairs import alignment, judging
from demon_data.synth import video as synthetic


def test_angular_velocity_of_a_steady_turn():
    """A camera turning at 60 deg/s about its own x axis, frames 1/30 s apart."""
    times = np.arange(6) / 30.0
    R = np.stack([Rotation.from_rotvec([np.radians(60.0) * t, 0, 0]).as_matrix() for t in times])
    R = R @ Rotation.from_rotvec([0.1, 0.4, -0.2]).as_matrix()  # any start
    omega = judging.angular_velocity_deg(R, times)
    assert np.allclose(omega, [[60.0, 0.0, 0.0]] * 6, atol=1e-6)
    assert np.isnan(judging.angular_velocity_deg(R[:1], times[:1])).all()
    same_time = judging.angular_velocity_deg(R[:3], np.zeros(3))
    assert np.isnan(same_time).all()


def test_shutter_skew_by_hand():
    R12 = torch.as_tensor(Rotation.from_rotvec([0, 0, np.pi / 2]).as_matrix())[None]  # a quarter turn about z
    omega1, omega2 = np.array([[40.0, 0.0, 0.0]]), np.array([[0.0, 40.0, 0.0]])
    # R12 carries view 1's x axis onto view 2's y axis: the two angular velocities agree.
    assert float(judging.shutter_skew_deg(omega1, omega2, R12, 0.03)[0]) < 1e-9
    opposite = np.array([[0.0, -40.0, 0.0]])
    assert abs(float(judging.shutter_skew_deg(omega1, opposite, R12, 0.03)[0]) - 80.0 * 0.015) < 1e-9


def test_judgement_names_the_first_limit_exceeded():
    limits = judging.JudgeLimits(max_angular_speed=90, max_shutter_skew=0.65, max_rotation_sd=0.12, min_spread=0.375)
    reasons = judging.judgement(limits, [50, 95, 50, 50, 50, np.nan], [50, 10, 50, 50, 50, 50],
                                [0.1, 0.1, 0.9, 0.1, 0.1, np.nan], [0.05, 0.05, 0.05, 0.2, 0.05, 0.05],
                                [0.5, 0.5, 0.5, 0.5, 0.25, 0.5])
    assert reasons == [None, "angular speed", "shutter skew", "rotation uncertainty", "point spread", None]
    assert judging.judgement(limits, [50], [50], [0.1], [np.nan], [0.5]) == ["rotation uncertainty"]
    assert judging.judgement(judging.JudgeLimits(), [500], [500], [9], [9], [0]) == [None]


def test_rotation_uncertainty_of_diagonal_normal_equations():
    hessian = torch.diag(torch.tensor([400.0, 100.0, 2500.0], dtype=torch.float64))[None]
    sd, condition = alignment.rotation_uncertainty_deg(hessian, torch.tensor([0.02], dtype=torch.float64))
    assert abs(float(sd[0]) - np.degrees(0.02 / 10.0)) < 1e-9  # the worst direction: 1 / sqrt(100)
    assert abs(float(condition[0]) - 25.0) < 1e-9
    singular = alignment.rotation_uncertainty_deg(torch.zeros(1, 3, 3, dtype=torch.float64),
                                                   torch.tensor([0.02], dtype=torch.float64))
    assert torch.isnan(singular[0]).all() and torch.isnan(singular[1]).all()


def test_point_spread_counts_occupied_cells():
    pixels = torch.tensor([[[10.0, 10.0], [30.0, 5.0], [70.0, 50.0], [75.0, 55.0]]])
    used = torch.tensor([[True, True, True, False]])
    assert abs(float(alignment.point_spread(pixels, used, (60, 80))[0]) - 3 / 16) < 1e-9  # 3 cells of 16


def test_alignment_reports_how_well_it_is_determined():
    """Textured views: small uncertainty, points all over the image; a flat image: nothing aligned."""
    size = (64, 48)
    K = geometry.demon_intrinsics(*size).numpy()
    R, t = synthetic.orbit_trajectory(6, step=0.03)
    images, depths = synthetic.render_video(K, R, t, size)
    Kt = torch.as_tensor(K, dtype=torch.float32)
    image1 = torch.from_numpy(images[0]).permute(2, 0, 1)[None].float() / 255
    image2 = torch.from_numpy(images[4]).permute(2, 0, 1)[None].float() / 255
    motion = geometry.relative_motion(*(torch.as_tensor(a)[None] for a in (R[0], t[0], R[4], t[4])))
    R12, t12 = (m.float() for m in motion)
    reference = alignment.Reference(alignment.grey(image1)[0], torch.from_numpy(depths[0]), Kt)
    result = alignment.photometric_correction(reference, alignment.grey(image2), R12, t12)
    assert float(result["rotation_sd_deg"][0]) < 0.5 and float(result["spread"][0]) >= 0.5
    flat = alignment.photometric_correction(reference, torch.full((1, 48, 64), 0.5), R12, t12)
    assert not float(flat["rotation_deg"][0]) > 0.5  # nothing pulls a flat image (0 or NaN)


def test_sensor_video_rows_are_rendered_at_their_own_times():
    """With a rolling shutter and no blur, each image row is the row of a global-shutter view
    rendered at that row's time; depth is the frame's global-shutter depth."""
    size = (32, 24)
    sensor = synthetic.SensorModel(readout=0.03, exposure=0.0, depth_noise=False, angular_speed=120.0)
    K, images, depths, R, t, times = synthetic.sensor_video(3, size, sensor, seed=4)
    rows = ((np.arange(size[1]) + 0.5) / size[1] - 0.5) * sensor.readout
    for row in (0, 12, 23):
        R_row, t_row = synthetic.shaky_trajectory([times[1] + rows[row]], sensor, seed=4)
        view, _ = synthetic.render_room(K, R_row[0], t_row[0], size)
        assert np.abs(view[row].astype(int) - images[1][row].astype(int)).max() <= 1
    _, frame_depth = synthetic.render_room(K, R[1], t[1], size)
    assert np.allclose(depths[1], frame_depth)  # recorded poses are the frame's (no offset)
    global_top = synthetic.render_room(K, R[1], t[1], size)[0][0]
    assert np.abs(global_top.astype(int) - images[1][0].astype(int)).mean() > 2  # the shutter shows


def test_sensor_video_blur_noise_and_speed():
    size = (32, 24)
    sensor = synthetic.SensorModel(readout=0.0, exposure=0.02, blur_samples=3)
    K, images, depths, R, t, times = synthetic.sensor_video(2, size, sensor, seed=1)
    views = []
    for offset in (-0.02 / 3, 0.0, 0.02 / 3):  # the three renders' times over the 20 ms exposure
        R_at, t_at = synthetic.shaky_trajectory([times[0] + offset], sensor, seed=1)
        views.append(synthetic.render_room(K, R_at[0], t_at[0], size)[0])
    mean = np.mean([v.astype(float) for v in views], 0)
    assert np.abs(mean - images[0]).max() <= 1.0  # the average of the renders over the exposure
    exact = synthetic.render_room(K, R[0], t[0], size)[1]
    noise = depths[0] - exact
    assert 0 < np.abs(noise).mean() < 0.01 and np.allclose(depths[0] * 1000, np.round(depths[0] * 1000), atol=1e-3)
    poses, _ = synthetic.shaky_trajectory(np.arange(120) / 30.0, synthetic.SensorModel(angular_speed=80.0))
    speed = np.linalg.norm(judging.angular_velocity_deg(poses, np.arange(120) / 30.0), axis=1)
    assert 50 < np.median(speed) < 110  # the wobble turns at about the asked speed


def _shaky_relative(times1, times2, sensor, seed):
    """Relative rotations between the trajectory's poses at ``times1`` and ``times2`` (exact)."""
    R1, _ = synthetic.shaky_trajectory(times1, sensor, seed=seed)
    R2, _ = synthetic.shaky_trajectory(times2, sensor, seed=seed)
    return R2 @ np.transpose(R1, (0, 2, 1))


def test_shutter_skew_from_frame_poses_matches_the_rows_own_poses():
    """The skew from 30 Hz frame poses against the rows' exact poses: half the angle between
    the relative rotations of the first and of the last rows."""
    sensor, seed, readout = synthetic.SensorModel(angular_speed=80.0), 3, 0.025
    times = np.arange(30) / sensor.fps
    R, _ = synthetic.shaky_trajectory(times, sensor, seed=seed)
    omega = judging.angular_velocity_deg(R, times)
    pairs = [(2, 9), (5, 20), (10, 14), (12, 27)]
    i, j = (np.array(k) for k in zip(*pairs))
    R12 = torch.as_tensor(R[j] @ np.transpose(R[i], (0, 2, 1)))
    skew = judging.shutter_skew_deg(omega[i], omega[j], R12, readout).numpy()
    first = _shaky_relative(times[i] - readout / 2, times[j] - readout / 2, sensor, seed)
    last = _shaky_relative(times[i] + readout / 2, times[j] + readout / 2, sensor, seed)
    exact = np.degrees(Rotation.from_matrix(first @ np.transpose(last, (0, 2, 1))).magnitude()) / 2
    assert np.all(exact > 0.2) and np.allclose(skew, exact, atol=0.2), (skew, exact)  # one-sided differences


@pytest.mark.slow
def test_filter_rejects_pairs_it_cannot_judge_under_their_own_reason(tmp_path):
    from demon_data.pairs.engine import SequenceFilter
    from demon_data.pairs.presets import OFF, settings_for
    from demon_data.pairs.summary import rejection_table
    from demon_data.sources import sun3d

    sensor = synthetic.SensorModel(angular_speed=50.0, readout=0.05)  # slow enough to judge, a slow shutter
    K, images, depths, R, t, _ = synthetic.sensor_video(16, (64, 48), sensor, seed=2)
    sun3d.write_sequence(str(tmp_path), "room/shaky", images, depths, K, R, t, fps=sensor.fps)
    sequence = sun3d.read_sequence(str(tmp_path), "room/shaky")
    settings = settings_for("paper", stride=1, max_partners=10 ** 6, shutter_readout=sensor.readout)
    engine = SequenceFilter(sequence, settings, np.random.SeedSequence(0), record=True)
    result = engine.run()
    reasons = [reason for _, _, reason in engine.decisions]
    assert reasons.count("pose check cannot judge: shutter skew") > 0
    for pair in result.pairs:
        assert pair.scores["shutter_skew"] <= settings.max_shutter_skew
        assert pair.scores["angular_speed"] <= settings.max_angular_speed
        assert pair.scores["rotation"] <= settings.max_rotation
    counters = result.counters
    bins = {k: v for k, v in counters.items() if k.startswith("rotation ")}
    assert sum(v for k, v in bins.items() if k.endswith(": candidates")) == counters["candidates"]
    assert sum(v for k, v in bins.items() if k.endswith(": kept")) == counters["pairs kept"] == len(result.pairs)
    table = rejection_table(counters)
    assert "rejected: pose check cannot judge: shutter skew" in table and "by rotation:" in table
    # Without the readout the skew is not measured: those pairs reach the pose check.
    unknown = SequenceFilter(sequence, settings.replace(shutter_readout=OFF), np.random.SeedSequence(0), record=True)
    unknown.run()
    assert not any("shutter skew" in reason for _, _, reason in unknown.decisions)


def _generality_study():
    from conftest import load_bench

    return load_bench("studies/generality")


def _row(error, rotation=15.0, speed=50.0, sd=0.05, spread=0.75, correction=0.5):
    return {"i": 0, "error": error, "rotation": rotation, "speed1": speed, "speed2": speed, "skew per second": 10.0,
            "rotation_deg": correction, "rotation_sd_deg": sd, "spread": spread}


def test_generality_counts_a_pair_the_check_cannot_judge_as_not_kept():
    bench = _generality_study()
    rows = [_row("correct"), _row("correct", speed=200.0), _row("correct", correction=2.0),
            _row("correct", rotation=40.0), _row("correct", sd=float("nan")),
            _row("2 deg", correction=2.5), _row("2 deg", correction=1.0)]
    rates = bench.keep_rates(rows)
    right, wrong = rates["correct"], rates["2 deg"]
    # The 40-degree pair fails a geometric criterion (the rotation limit): outside both counts.
    assert (right["pairs"], right["geometric"], right["judged"], right["kept"]) == (5, 4, 2, 1)
    assert right["why not"] == {"angular speed": 1, "pose correction": 1, "rotation uncertainty": 1}
    assert (wrong["geometric"], wrong["judged"], wrong["kept"]) == (2, 2, 1)
    # Without frame times the speed rule cannot apply: the fast pair is judged (and kept).
    untimed = bench.keep_rates(bench.untimed(rows))["correct"]
    assert (untimed["judged"], untimed["kept"]) == (3, 2)
    assert bench.keep_rates(rows, judging.JudgeLimits())["correct"]["judged"] == 4


def test_a_recording_without_times_reads_the_same_frames_and_no_speeds(tmp_path):
    from demon_data.sources import tum

    bench = _generality_study()
    K = tum.camera_matrix("fr3", (64, 48))
    _, images, depths, R, t, times = synthetic.sensor_video(6, (64, 48), synthetic.SensorModel(), seed=3, K=K)
    tum.write_sequence(str(tmp_path / "tum"), "rgbd_dataset_freiburg3_room", images, depths, R, t)
    timed = tum.read_sequence(str(tmp_path / "tum"), "rgbd_dataset_freiburg3_room")
    read = bench.without_times(timed, str(tmp_path / "frames"))
    assert np.isnan([f.timestamp for f in read.frames]).all()
    assert np.allclose(read.K, timed.K, atol=1e-6)
    for a, b in zip(timed.frames, read.frames):
        (image_a, depth_a), (image_b, depth_b) = timed.load(a), read.load(b)
        assert np.array_equal(image_a, image_b) and np.array_equal(depth_a, depth_b)
        assert np.allclose(a.R, b.R, atol=1e-8) and np.allclose(a.t, b.t, atol=1e-8)
    omega = judging.angular_velocity_deg(np.stack([f.R for f in read.frames]), [f.timestamp for f in read.frames])
    assert np.isnan(omega).all()
    assert np.isfinite(judging.angular_velocity_deg(np.stack([f.R for f in timed.frames]),
                                                    [f.timestamp for f in timed.frames])).all()
