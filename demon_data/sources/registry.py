"""The video datasets that the filter commands read: one registration per source.

A :class:`VideoSource` names a dataset (``sun3d``), the prefix of its shards (``sun3d``),
its command (``filter-sun3d``), how to list and read its sequences, and the reader's options:
a dataclass in the reader's module whose fields are the reader's keyword defaults and become
the command's reader options (help text in the field metadata,
:mod:`demon_data.sources.reader_options`). :mod:`demon_data.commands.filter_video` makes one command
per registered source and :mod:`demon_data.jobs.video` looks the source up by name in every
work unit, so a new dataset is a reader module and one :func:`register_source` call at the
end of this file.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from ..errors import InputError
from . import licences, posed_frames, scannet, sevenscenes, sun3d, tum
from .frames import Sequence


@dataclass(frozen=True)
class VideoSource:
    name: str  # the source in params, sample keys and meta.json
    title: str  # the dataset's name in the --help text
    shard_name: str  # shard file prefix: {shard_name}-{split}-{index}.tar
    command: str  # the demon-data command that filters it
    help: str  # one line for the command list
    description: str  # the command's --help text
    list_sequences: Callable[[str], list[str]]  # root -> sequence names, in a fixed order
    read_sequence: Callable[..., Sequence]  # (root, name, **reader options) -> Sequence; raises SequenceError
    options: type  # dataclass of the reader's keyword options, their defaults (in the reader's module)
    layout: str  # where a sequence is expected under the root, for the error when none is found
    short_name: Callable[[str], str] | None = None  # the alias sequence lists may use (TUM's fr1_desk)
    test_sequences: tuple[str, ...] = ()  # the test split when no --split-file is given
    licence: licences.Licence | None = None  # the dataset's terms and citation, for the dataset card

    def read(self, root: str, name: str, options: dict) -> Sequence:
        return self.read_sequence(root, name, **options)


_SOURCES: dict[str, VideoSource] = {}


def register_source(source: VideoSource) -> None:
    if source.name in _SOURCES:
        raise ValueError(f"video source {source.name!r} is registered twice")
    _SOURCES[source.name] = source


def get_source(name: str) -> VideoSource:
    if name not in _SOURCES:
        raise InputError(f"unknown video source {name!r}; known: {', '.join(sorted(_SOURCES))}")
    return _SOURCES[name]


def video_sources() -> list[VideoSource]:
    """Every registered source, in registration order."""
    return list(_SOURCES.values())


register_source(VideoSource(
    name="sun3d",
    title="SUN3D",
    shard_name="sun3d",
    command="filter-sun3d",
    help="SUN3D videos -> filtered pair shards",
    description="""\
Sample image pairs from SUN3D sequences ({root}/{location}/{sequence}/ with image/,
depthTSDF/ or depth/, extrinsics/, intrinsics.txt) and keep those that pass the filter:
by default the paper's (baseline >= 5 cm, >= 50 % of view 1 visible in view 2, photo-
consistency as a photometric pose check: direct alignment may correct the stored rotation
by at most --max-pose-correction degrees), or the authors' released script with --preset
released-code.
Pairs are written at DeMoN's intrinsics (--size) in metres, with the scores that admitted
them in meta.json; the table at the end counts every rejection by criterion.""",
    list_sequences=sun3d.list_sequences,
    read_sequence=sun3d.read_sequence,
    options=sun3d.SUN3DOptions,
    layout="{location}/{sequence}/image/",
    licence=licences.SUN3D,
))

register_source(VideoSource(
    name="tum",
    title="TUM RGB-D",
    shard_name="rgbd",
    command="filter-rgbd",
    help="TUM RGB-D videos -> filtered pair shards",
    description="""\
Sample image pairs from TUM RGB-D SLAM sequences ({root}/{sequence}/ with rgb.txt,
depth.txt, groundtruth.txt) and keep those that pass the filter (see filter-sun3d).
Images and depth are associated by nearest timestamp; poses are interpolated at the image
time between ground-truth samples less than --max-pose-gap apart, else taken from the nearest
sample within --max-pose-dt (frame-rate ground truth works either way); rotations a little
off orthonormal (rounded exports) are projected onto SO(3), the largest correction reported;
fr1/fr2 images and depth undistorted with their calibrations. --split test without
--split-file uses the authors' test sequences: fr2_flowerbouquet, fr2_metallic_sphere,
fr3_teddy, fr1_desk, fr2_360_hemisphere, fr2_rpy.""",
    list_sequences=tum.list_sequences,
    read_sequence=tum.read_sequence,
    options=tum.TUMOptions,
    layout="{sequence}/rgb.txt",
    short_name=tum.short_name,
    test_sequences=tum.TEST_SEQUENCES,
    licence=licences.TUM_RGBD,
))

register_source(VideoSource(
    name="7scenes",
    title="7-Scenes / 3DMatch",
    shard_name="7scenes",
    command="filter-7scenes",
    help="7-Scenes and 3DMatch RGB-D sequences -> filtered pair shards",
    description="""\
Sample image pairs from 7-Scenes or 3DMatch sequences ({root}/{scene}/{seq}/ with
frame-NNNNNN.color.png or .jpg, frame-NNNNNN.depth.png in millimetres (0 and 65535 unknown),
frame-NNNNNN.pose.txt 4x4 camera-to-world) and keep those that pass the filter (see
filter-sun3d). K comes from camera-intrinsics.txt in the sequence or scene folder, else
7-Scenes' 585 px focal length and principal point (320, 240). 7-Scenes' colour and depth
cameras are not registered: the depth camera's K and poses are used for both, so colour
lies a few pixels off its depth (--depth-suffix reads registered depth where you have it;
--color-intrinsics and --color-offset reproject depth into a colour camera you calibrated).
Lost tracking (infinite poses) and missing or broken pose files are skipped and counted.
The layout has no frame times: give --frame-rate where you know it, else the pose check's
angular-speed and shutter-skew rules are not applied (the summary says so).""",
    list_sequences=sevenscenes.list_sequences,
    read_sequence=sevenscenes.read_sequence,
    options=sevenscenes.SevenScenesOptions,
    layout="{scene}/{seq}/frame-NNNNNN.color.png",
    licence=licences.SEVEN_SCENES,
))

register_source(VideoSource(
    name="scannet",
    title="ScanNet",
    shard_name="scannet",
    command="filter-scannet",
    help="ScanNet scenes (SensReader export) -> filtered pair shards",
    description="""\
Sample image pairs from exported ScanNet scenes ({root}/{scene}/ with color/N.jpg,
depth/N.png in millimetres, pose/N.txt 4x4 camera-to-world, intrinsic/intrinsic_color.txt and
intrinsic_depth.txt) and keep those that pass the filter (see filter-sun3d). Colour images
(1296x968) are resampled into the registered depth camera (640x480), so image and depth
share its K. Frames whose pose is -inf (tracking lost) are skipped and counted.""",
    list_sequences=scannet.list_sequences,
    read_sequence=scannet.read_sequence,
    options=scannet.ScanNetOptions,
    layout="{scene}/color/N.jpg",
    licence=licences.SCANNET,
))

register_source(VideoSource(
    name="frames",
    title="posed RGB-D frames",
    shard_name="frames",
    command="filter-frames",
    help="any posed RGB-D recording (a file per frame, or nerfstudio's transforms.json) -> filtered pair shards",
    description="""\
Sample image pairs from any posed RGB-D recording and keep those that pass the filter (see
filter-sun3d). The layout is told by options, paths inside the recording folder (--root, or
each --sequences folder under it): --color and --depth (folders or glob patterns; depth as
16-bit PNG with --depth-scale units per metre, default 1000, or EXR / NPY in metres),
--poses (one file with a row per frame, a 4x4 row-major or TUM's 'timestamp tx ty tz qx qy
qz qw', or a file per frame holding a 4x4) with --pose-direction (required for 4x4 poses),
--intrinsics (a 3x3 file or fx,fy,cx,cy; --pixel-centre integer, OpenCV's, by default) and
--match name or order; or --transforms, nerfstudio's transforms.json with depth_file_path
(OpenGL camera axes converted). Frame times come from TUM pose lines or --frame-rate, else
the pose check's angular-speed and shutter-skew rules are not applied. The summary lists
every default taken about the input under 'assumed'; a layout that cannot be read is one
line naming the file and what was expected. docs/filter-frames.md shows each layout.""",
    list_sequences=posed_frames.list_sequences,
    read_sequence=posed_frames.read_sequence,
    options=posed_frames.FramesOptions,
    layout="the recording folder itself",
    licence=posed_frames.LICENCE,
))
