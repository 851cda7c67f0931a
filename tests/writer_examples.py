"""The inputs of the writers' example runs (:class:`demon_data.writers.Example`), made into
one folder: the fault tests' synthetic SUN3D and TUM videos and DeMoN h5 files, a COLMAP
reconstruction, NYU files and, where the real TUM
frames are present, those frames in the SUN3D, TUM, 7-Scenes and ScanNet layouts.
``bench/identity.py`` and ``tests/test_writers.py`` run the examples on them."""

from __future__ import annotations

from pathlib import Path

from realdata import TUM_ROOT

DONE = "done"


def real_frames():
    """The usable frames of the real TUM folder, undistorted, with their poses."""
    import numpy as np

    from demon_data.sources import tum

    sequence = tum.read_sequence(str(TUM_ROOT), tum.list_sequences(str(TUM_ROOT))[0])
    frames = [frame for frame in sequence.frames if frame.usable]
    images, depths = zip(*(sequence.load(frame) for frame in frames))
    R = np.stack([frame.R for frame in frames])
    t = np.stack([frame.t for frame in frames])
    return sequence.K, list(images), list(depths), R, t, sequence.size


def make_inputs(base: Path, real: bool = True) -> Path:
    """Every example's input under ``base``, once (``base/done`` says they are there); the real
    frames' layouts only with ``real`` (they take most of the time)."""
    if (base / DONE).exists():
        return base
    import numpy as np

    from faults import make_inputs as fault_inputs
    from test_colmap_filter import write_reconstruction
    from test_nyu_select import rgb, texture, write_labeled, write_raw_scene

    from demon_data.sources import scannet, sevenscenes, sun3d, tum

    base.mkdir(parents=True, exist_ok=True)
    fault_inputs(base)
    write_reconstruction(base / "colmap")
    frames = [rgb(texture(3), shift) for shift in (-9.0, 0.0, 0.0, 0.5, 4.0, 9.0)]
    names = write_raw_scene(str(base / "nyu-raw" / "bedroom_0001a"), frames)
    rng = np.random.default_rng(0)
    height, width = frames[0].shape[:2]
    depths = rng.uniform(0.5, 9.0, (2, height, width)).astype(np.float32)
    write_labeled(str(base / "nyu_depth_v2_labeled.mat"), [rgb(texture(5)), rgb(texture(6))], depths, depths,
                  [f"bedroom_0001a/{names[1]}", f"bedroom_0001a/{names[4]}"], ["bedroom_0001"] * 2)
    if real and TUM_ROOT.is_dir():
        K, images, depths, R, t, size = real_frames()
        sun3d.write_sequence(str(base / "real-sun3d"), "real/tum", images, depths, K, R, t)
        tum.write_sequence(str(base / "real-tum"), "rgbd_dataset_freiburg1_real", images, depths, R, t)
        sevenscenes.write_sequence(str(base / "real-7scenes"), "real/seq-01", images, depths, R, t, K=K)
        scannet.write_sequence(str(base / "real-scannet"), "scene0000_00", images, depths, R, t, K, K, size)
    (base / DONE).write_text("")
    return base
