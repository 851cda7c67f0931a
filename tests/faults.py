"""The fault tests' inputs and what they compare: shard bytes, manifest entries, leftovers."""

import contextlib
import errno
import io
import json
import os
import signal
import sys
from pathlib import Path
from unittest import mock

import numpy as np
import webdataset

from demon_data.cli import main
from forked import run_forked

SMALL = ["--workers", "0", "--quiet"]


def run_killing_itself(point: str, when: int, argv: list[str]) -> None:
    """Run the command, SIGKILLing this process's group at the ``when``-th arrival at ``point``
    (``mid-shard``, ``shard-rename`` or ``manifest-rename``); exit with its status."""
    arrivals = 0

    def arrive():
        nonlocal arrivals
        arrivals += 1
        if arrivals == when:
            os.killpg(0, signal.SIGKILL)

    if point == "mid-shard":
        write = webdataset.TarWriter.write

        def patched_write(self, record):
            written = write(self, record)
            arrive()
            return written
        webdataset.TarWriter.write = patched_write
    else:
        replace = os.replace
        suffix = {"shard-rename": ".tar", "manifest-rename": "manifest.json"}[point]

        def patched_replace(source, target):
            if str(target).endswith(suffix):
                arrive()
            return replace(source, target)
        os.replace = patched_replace
    sys.exit(main(argv))


def kill_at_point(argv, point: str, when: int) -> int:
    """Run the command in a process of its own session (forked from this one's forkserver,
    :mod:`forked`: no new interpreter's start and torch import) that SIGKILLs its group at the
    ``when``-th arrival at ``point`` (``mid-shard``, ``shard-rename`` or ``manifest-rename``);
    its exit status."""
    return run_forked(run_killing_itself, point, when, [str(arg) for arg in argv])


def rerun_and_resume_give(reference: Path, argv: list[str], work: Path) -> None:
    """Assert that ``argv`` (a writer's command without ``--out``) writes ``reference``'s bytes
    again in a fresh run, and in a run killed at its second shard rename then run again."""
    assert main([*argv, "--out", str(work / "again")]) == 0
    assert same_output(reference, work / "again")
    killed = work / "killed"
    assert kill_at_point([*argv, "--out", str(killed)], "shard-rename", 2) != 0
    assert main([*argv, "--out", str(killed)]) == 0
    assert same_output(reference, killed)


def tars(directory: Path) -> dict[str, bytes]:
    return {path.name: path.read_bytes() for path in sorted(Path(directory).glob("*.tar"))}


def shard_entries(directory: Path) -> list[dict]:
    """The manifest's shard entries without their (run-dependent) timings."""
    shards = json.loads((Path(directory) / "manifest.json").read_text())["shards"]
    return [{key: value for key, value in shard.items() if key != "timings"} for shard in shards]


def leftovers(directory: Path) -> list[str]:
    """Temporary files an interrupted write leaves (shard ``.part``, manifest ``.tmp``)."""
    return sorted(path.name for path in Path(directory).iterdir() if path.name.endswith((".part", ".tmp")))


def same_output(a: Path, b: Path) -> bool:
    """Byte-identical shards and manifest shard entries, complete manifests, no leftovers."""
    complete = all(json.loads((Path(d) / "manifest.json").read_text())["complete"] for d in (a, b))
    return complete and tars(a) == tars(b) and shard_entries(a) == shard_entries(b) and not leftovers(a) + leftovers(b)


def make_inputs(base: Path) -> Path:
    """Small valid inputs under ``base``: synth shards (2 shards), a SUN3D root and a TUM root
    with two 12-frame 64x48 room videos each, two DeMoN h5 files of three groups."""
    from demon_data.sources import sun3d, tum
    from demon_data.synth import video as synthetic
    from test_h5_format import make_view, write_demon_file

    assert main(["synth", "--n", "8", "--size", "64x48", "--pairs-per-scene", "2", "--samples-per-shard", "4",
                 "--out", str(base / "shards"), *SMALL]) == 0
    for seed, name in enumerate(("room/take", "hall/take")):
        K, images, depths, R, t = synthetic.video_with_faults(12, (64, 48), seed=seed)
        sun3d.write_sequence(str(base / "sun3d"), name, images, depths, K, R, t)
    K_fr3 = tum.camera_matrix("fr3", (64, 48))
    for seed, name in enumerate(("rgbd_dataset_freiburg3_office", "rgbd_dataset_freiburg3_desk"), start=2):
        K, images, depths, R, t = synthetic.video_with_faults(12, (64, 48), seed=seed, K=K_fr3)
        tum.write_sequence(str(base / "tum"), name, images, depths, R, t)
    rng = np.random.default_rng(0)
    for name in ("sun3d_train.h5", "rgbd_train.h5"):
        write_demon_file(str(base / name), {
            f"scene_{k}-000{k}": ([make_view(rng), make_view(rng)], [0, 1, 1, 0], "camera_z") for k in range(3)})
    return base


@contextlib.contextmanager
def a_full_disk(budget: int):
    """Within it, the files the writers open for output (:mod:`demon_data.shards.atomic`) take
    ``budget`` bytes in all before every further write fails with ENOSPC."""
    from demon_data.shards import atomic

    left = budget

    class FullDisk(io.FileIO):
        def write(self, data):
            nonlocal left
            left -= len(data)
            if left < 0:
                raise OSError(errno.ENOSPC, "No space left on device")
            return super().write(data)

    def open_on_a_full_disk(path, mode="r", *args, **kwargs):
        if "w" in mode:
            file = FullDisk(path, "w")
            return file if "b" in mode else io.TextIOWrapper(file)
        return open(path, mode, *args, **kwargs)

    with mock.patch.object(atomic, "open", open_on_a_full_disk, create=True):
        yield
