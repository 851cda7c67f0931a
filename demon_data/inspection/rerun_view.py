"""A set as a Rerun recording: its cameras in one world per scene, each view's image, depth
and lifted points, which views each sample joins, and the candidates a writer judged.

Layout of the recording (docs/viewing.md):

- ``/{scene}`` per scene or sequence (``{source}-{scene}`` sanitised): a world of its own,
  in the world frame the samples' poses are given in;
- ``/{scene}/cameras/{frame}``: each distinct frame once, at the time of the first sample
  that holds it: its camera-to-world ``Transform3D`` (``R^T``, ``-R^T t`` from the stored
  world-to-camera ``R``, ``t``) and its ``Pinhole`` (the stored ``K``, the image size,
  OpenCV axes: x right, y down, z forward; pixel centres at ``+0.5`` in both, as in
  docs/conventions.md), with ``image`` and ``depth`` below it (sky and unknown depth as 0);
- ``/{scene}/points/{frame}``: the points the view's depth lifts to, in the world, coloured
  by its image, at most ``points_per_view`` of them (an even subsample);
- ``/{scene}/samples/{key}``: a line from the key camera to each source camera and the
  sample's scores (``scores``, a text document);
- ``/{scene}/decisions``: with a decisions file, one text line per candidate (``kept`` or
  ``rejected: <reason>`` with what it judged and its measurements), and where its cameras are known a line
  between them or a point for one camera (green kept, red rejected) under ``kept/`` or ``rejected/``.

A sample whose views have no pose (motion unknown) is drawn under ``/{scene}/unposed/{key}``
with its key view at the origin; a pair stored without world poses has its view 1 there.
Time lines: ``sample`` (reading order), ``decision`` (the decisions file's order) and, for a
recording's candidates, ``frame`` (the position of the pair's first frame in its sequence).
Memory stays bounded: only each camera's centre is kept, to draw links and decisions.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import json

import numpy as np

from ..errors import InputError
from ..sample import Sample, sanitize_key

RERUN_HINT = "pip install 'demon-data[view]' (Rerun's SDK, rerun-sdk[numpy1])"
KEPT_COLOUR, REJECTED_COLOUR, LINK_COLOUR = (40, 200, 80), (230, 50, 40), (250, 200, 40)


def import_rerun():
    """The ``rerun`` module; a one-line error saying how to get it where it is missing."""
    try:
        import rerun
    except ImportError:
        raise InputError(f"demon-data view needs Rerun, which is not installed here: {RERUN_HINT}") from None
    return rerun


def world_of(source: str, scene: str) -> str:
    """The root entity of a scene's world."""
    return sanitize_key(f"{source}-{scene}")


def scene_selected(sample: Sample, pattern: str | None) -> bool:
    """Whether ``--scene PATTERN`` (a glob on ``scene`` or ``source/scene``) keeps the sample."""
    return pattern is None or any(fnmatch.fnmatchcase(name, pattern)
                                  for name in (sample.scene, f"{sample.source}/{sample.scene}"))


def camera_to_world(view) -> tuple[np.ndarray, np.ndarray]:
    """``(R^T, -R^T t)``: the camera's orientation and centre in the world."""
    rotation = np.asarray(view.R, np.float64).T
    return rotation, -rotation @ np.asarray(view.t, np.float64)


def lifted_points(view, limit: int) -> tuple[np.ndarray, np.ndarray]:
    """At most ``limit`` world points of the view's finite, positive depth and their colours."""
    from ..geometry import np as geometry

    depth = np.asarray(view.depth, np.float64)
    valid = np.flatnonzero(np.isfinite(depth) & (depth > 0))
    chosen = valid[:: max(1, -(-len(valid) // limit))] if limit else valid[:0]
    points = geometry.backproject(depth, np.asarray(view.K, np.float64)).reshape(-1, 3)[chosen]
    rotation, centre = camera_to_world(view)
    return points @ rotation.T + centre, view.image.reshape(-1, 3)[chosen]


@dataclasses.dataclass
class ViewSummary:
    samples: int = 0
    scenes: int = 0
    cameras: int = 0
    points: int = 0
    decisions: int = 0
    rejected: int = 0
    drawn_decisions: int = 0


class SetRecording:
    """Logs samples and decision lines of one set into a Rerun recording stream."""

    def __init__(self, rr, stream, points_per_view: int, jpeg_quality: int | None):
        self.rr, self.stream = rr, stream
        self.points_per_view, self.jpeg_quality = points_per_view, jpeg_quality
        self.centres: dict[str, dict[str, np.ndarray]] = {}  # world -> frame -> camera centre
        self.summary = ViewSummary()

    def log_sample(self, index: int, sample: Sample) -> None:
        self.stream.set_time("sample", sequence=index)
        world = world_of(sample.source, sample.scene)
        if world not in self.centres:
            self.centres[world] = {}
            self.summary.scenes += 1
        posed = sample.motion_known and sample.world_poses
        root = f"{world}/cameras" if posed else f"{world}/unposed/{sanitize_key(sample.key)}"
        cameras = self.centres[world] if posed else {}
        for view in sample.views:
            if view.frame not in cameras:
                cameras[view.frame] = self._log_camera(root, view, world if posed else root)
        if posed:
            self._log_links(world, sample)
        self.summary.samples += 1

    def _log_camera(self, root: str, view, points_root: str) -> np.ndarray:
        rr, path = self.rr, f"{root}/{sanitize_key(view.frame)}"
        if view.R is None:
            rotation, centre = np.eye(3), np.zeros(3)
        else:
            rotation, centre = camera_to_world(view)
        self.stream.log(path, rr.Transform3D(translation=centre, mat3x3=rotation))
        width, height = view.size
        self.stream.log(path, rr.Pinhole(image_from_camera=np.asarray(view.K, np.float64), resolution=[width, height],
                                         camera_xyz=rr.ViewCoordinates.RDF))
        image = rr.Image(view.image)
        self.stream.log(f"{path}/image", image if self.jpeg_quality is None else image.compress(self.jpeg_quality))
        if view.depth is not None:
            depth = np.where(np.isfinite(view.depth), view.depth, 0).astype(np.float32)
            self.stream.log(f"{path}/depth", rr.DepthImage(depth, meter=1.0))
            if view.R is not None and self.points_per_view:
                points, colours = lifted_points(view, self.points_per_view)
                self.stream.log(f"{points_root}/points/{sanitize_key(view.frame)}",
                                rr.Points3D(points, colors=colours, radii=rr.Radius.ui_points(1.5)))
                self.summary.points += len(points)
        self.summary.cameras += 1
        return centre

    def _log_links(self, world: str, sample: Sample) -> None:
        rr, centres = self.rr, self.centres[world]
        key = centres[sample.key_view.frame]
        sources = [sample.views[number - 1] for number in sample.source_numbers]
        path = f"{world}/samples/{sanitize_key(sample.key)}"
        self.stream.log(path, rr.LineStrips3D([[key, centres[view.frame]] for view in sources], colors=LINK_COLOUR,
                                              labels=[f"{sample.key_view.frame} -> {view.frame}" for view in sources]))
        scores = {"sample": sample.scores, **{view.frame: view.scores for view in sources}}
        self.stream.log(f"{path}/scores", rr.TextDocument(json.dumps(scores, indent=1, sort_keys=True)))

    def log_decision(self, index: int, line: dict) -> None:
        """One candidate of a decisions file: a text line, and its cameras where they are known."""
        rr = self.rr
        self.stream.set_time("decision", sequence=index)
        world = self._world_of_line(line)
        verdict = "kept" if line.get("decision") == "kept" else f"rejected: {line.get('reason')}"
        if "index" in line:  # a recording's candidate: its first frame's position in the sequence
            self.stream.set_time("frame", sequence=int(line["index"][0]))
        judged = line.get("frames") or line.get("sample")
        text = f"{verdict} ({line.get('proposal') or 'pair'} {judged})"
        measured = {name: round(value, 4) for name, value in (line.get("measurements") or {}).items()
                    if isinstance(value, (int, float))}
        level = rr.TextLogLevel.INFO if verdict == "kept" else rr.TextLogLevel.WARN
        self.stream.log(f"{world}/decisions", rr.TextLog(f"{text} {json.dumps(measured)}" if measured else text,
                                                         level=level))
        centres = self._judged_centres(world, line)
        if centres:
            colour = KEPT_COLOUR if verdict == "kept" else REJECTED_COLOUR
            path = f"{world}/decisions/{'kept' if verdict == 'kept' else 'rejected'}/{index:07d}"
            if len(centres) == 1:
                self.stream.log(path, rr.Points3D(centres, colors=colour, labels=[text]))
            else:
                self.stream.log(path, rr.LineStrips3D([[centres[0], centre] for centre in centres[1:]], colors=colour,
                                                      labels=[text] * (len(centres) - 1)))
            self.summary.drawn_decisions += 1
        self.summary.decisions += 1
        self.summary.rejected += verdict != "kept"

    def _world_of_line(self, line: dict) -> str:
        """The world of a decision line: its source's and scene's (or sequence's), else the
        world already logged whose scene has that name."""
        scene = str(line.get("scene", line.get("sequence", "unknown")))
        if "source" in line:
            return world_of(line["source"], scene)
        named = [world for world in self.centres if world.endswith("-" + sanitize_key(scene))]
        return named[0] if len(named) == 1 else world_of("decisions", scene)

    def _judged_centres(self, world: str, line: dict) -> list[np.ndarray]:
        """The centres of the cameras a line judged: the proposed cameras of a renderer's line,
        or the logged cameras of a filter's two frames (none where a frame was not logged)."""
        if line.get("cameras"):
            return [camera_to_world(_Posed(camera["R"], camera["t"]))[1] for camera in line["cameras"]]
        known = self.centres.get(world, {})
        frames = [str(frame) for frame in line.get("frames") or ()]
        return [known[frame] for frame in frames] if frames and all(frame in known for frame in frames) else []


@dataclasses.dataclass
class _Posed:
    R: list
    t: list


def decision_lines(path):
    """The lines of a decisions file; a one-line error naming the file and line where one is not JSON."""
    try:
        with open(path) as file:
            for number, text in enumerate(file, 1):
                if text.strip():
                    try:
                        yield json.loads(text)
                    except json.JSONDecodeError as error:
                        raise InputError(f"{path}:{number}: not a decisions line ({error.msg})") from None
    except FileNotFoundError:
        raise InputError(f"{path}: no such decisions file") from None
