"""Real scenes end to end, as a user runs them: ``demon-data annotate`` then ``render-blendswap``
on every scene folder of ../shared/realscenes (and any ``--blend``), measured from what was written.

    .venv/bin/python bench/realscenes.py                                   # the table
    .venv/bin/python bench/realscenes.py --save bench/results/realscenes-before.md
    .venv/bin/python bench/realscenes.py --repo ../other-checkout --blend motel.blend --pairs 6

Each scene is annotated with the defaults (``--samples 4`` for the preview), then ``--pairs``
pairs are rendered at ``--size`` with 4 Cycles samples and ``--depth2``, the commands run as
``python -m demon_data`` from ``--repo`` in subprocesses, into a temporary folder. From the
shards written (views in metres where the annotation gives ``metres_per_unit``; where it does
not, a scene unit is taken for a metre and the row says so):

- written: pairs written of pairs asked (and the commands' exit statuses);
- shared: the median share of a view's pixels that one of the scene's own perspective cameras
  also sees (cast on the scene's triangles at 128 x 96, occlusion included,
  :class:`demon_data.blendswap.framing.SceneFraming`); ``-`` where the scene has none;
- close-up: the share of views with more than half of their pixels nearer than 0.5 m;
- span x2: the share of views whose valid depth spans at least a factor 2 from its 10th to its
  90th percentile;
- floor: the area of the union of the camera volumes' footprints (m^2);
- main rejection: the most frequent rejection or skip of the run (``pair given up`` only where
  alone, :mod:`demon_data.blendswap.shortfall`), its count and share of all, from the manifest;
- time: wall seconds of both commands.

With ``--sheets DIR`` each scene's annotation preview and contact sheet (``demon-data preview``)
are copied there, for a person to look at. The triangles and cameras the measures use are the
scene opened in this process as ``annotate`` opens it (this checkout's code).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent.parent
# This checkout leads the path, and bench/ is off it: bench/render.py would shadow the package render.
sys.path[:] = [str(HERE)] + [p for p in sys.path if Path(p or ".").resolve() != HERE / "bench"]

REAL_SCENES = HERE.parent / "shared" / "realscenes"
#: Depth nearer than this (m) is a close-up pixel; a view with more than half such pixels a close-up.
CLOSE = 0.5
#: Grid cells per metre for the floor area of the camera volumes' footprints.
CELLS_PER_METRE = 50


@dataclass
class Row:
    scene: str
    asked: int
    written: int = 0
    status: str = ""  # "annotate 0, render 0"
    shared: float | None = None
    close_ups: float | None = None
    spans: float | None = None
    floor: float | None = None
    rejection: str = ""
    seconds: float = 0.0
    notes: list[str] = field(default_factory=list)


def scene_file(folder: Path) -> Path:
    """The scene of a folder: its largest .blend (the others are libraries it links)."""
    blends = sorted(folder.glob("*.blend"), key=lambda path: path.stat().st_size)
    if not blends:
        raise SystemExit(f"{folder}: no .blend file")
    return blends[-1]


def demon_data(repo: Path, *argv) -> subprocess.CompletedProcess:
    """One command of ``repo``'s checkout, as a user runs it."""
    environment = {**os.environ, "PYTHONPATH": str(repo)}
    return subprocess.run([sys.executable, "-m", "demon_data", *map(str, argv)], cwd=repo, env=environment,
                          capture_output=True, text=True)


def last_line(process: subprocess.CompletedProcess) -> str:
    lines = (process.stderr.strip() or process.stdout.strip()).splitlines()
    return lines[-1] if lines else ""


def main_rejection(counters: dict) -> str:
    """``"inside geometry 2396 (99%)"``: a run's main rejection or skip (:func:`.shortfall.main_rejection`)."""
    from demon_data.blendswap.shortfall import main_rejection as main

    found = main({key.split(": ", 1)[1]: value for key, value in counters.items()
                  if key.startswith(("rejected: ", "blocks skipped: "))})
    return "none" if found is None else f"{found.reason} {found.count} ({100 * found.count / found.total:.0f}%)"


def floor_area(annotation, scale: float) -> float:
    """Square metres of the union of the camera volumes' footprints (rasterised)."""
    boxes = annotation.camera_volumes
    corners = np.concatenate([box.corners()[:, :2] for box in boxes])
    step = 1.0 / CELLS_PER_METRE / scale
    xs, ys = (np.arange(corners[:, i].min(), corners[:, i].max(), step) + step / 2 for i in range(2))
    grid = np.stack([axis.ravel() for axis in np.meshgrid(xs, ys)], 1)
    covered = np.zeros(len(grid), bool)
    for box in boxes:  # each box at its own height: footprints, not volumes
        covered |= box.contains(np.column_stack([grid, np.full(len(grid), box.center[2])]))
    return float(covered.sum()) * (step * scale) ** 2


def view_measures(views, scene, scale: float) -> dict:
    """The shared, close-up and depth-span measures of written ``views`` (:class:`demon_data.sample.View`)."""
    from demon_data.blendswap.framing import SceneFraming
    from demon_data.scenes.description import Camera

    depths = [view.depth for view in views if view.depth is not None]
    valid = [depth[np.isfinite(depth) & (depth > 0)] for depth in depths]
    spans = [float(np.percentile(d, 90) / np.percentile(d, 10)) >= 2 if len(d) else False for d in valid]
    close = [float((np.where(np.isfinite(d) & (d > 0), d, np.inf) < CLOSE).mean()) > 0.5 for d in depths]
    measures = {"close_ups": float(np.mean(close)) if close else None, "spans": float(np.mean(spans)) if spans else None}
    if scene.cameras and scene.space is not None:
        framing = SceneFraming(scene.space, tuple(scene.cameras), 0.0)
        shared = [framing.measure(Camera(view.R, np.asarray(view.t) / scale, view.K, *view.size)) for view in views]
        measures["shared"] = float(np.median(shared)) if shared else None
    return measures


def measure(repo: Path, blend: Path, pairs: int, size: str, work: Path, sheets: Path | None) -> Row:
    """Annotate ``blend``, render ``pairs`` pairs, and measure what was written."""
    from demon_data.annotations.format import load_annotation
    from demon_data.blendswap.opened_scene import open_scene
    from demon_data.shards.reader import iter_samples

    name = blend.parent.name if blend.parent.parent == REAL_SCENES else blend.stem
    row, started = Row(name, pairs), time.perf_counter()
    annotation_file, out = work / name / "annotations" / f"{blend.stem}.json", work / name / "shards"
    annotated = demon_data(repo, "annotate", blend.resolve(), "--out", annotation_file, "--samples", 4)
    rendered = None
    if annotation_file.is_file():
        rendered = demon_data(repo, "render-blendswap", "--scenes", blend.parent.resolve(), "--annotations",
                              annotation_file.parent, "--out", out, "--n", pairs, "--pairs-per-unit", pairs,
                              "--size", size, "--samples", 4, "--depth2", "--workers", 0, "--quiet")
    row.seconds = time.perf_counter() - started
    row.status = f"annotate {annotated.returncode}" + (f", render {rendered.returncode}" if rendered else "")
    if annotated.returncode:
        row.notes.append(f"annotate: {last_line(annotated)}")
    if rendered is not None and rendered.returncode:
        row.notes.append(f"render-blendswap: {last_line(rendered)}")
    if not annotation_file.is_file():
        return row
    annotation = load_annotation(annotation_file)
    scale = annotation.metres_per_unit or 1.0
    if annotation.metres_per_unit is None:
        row.notes.append("metres_per_unit unknown: a scene unit taken for a metre")
    row.floor = floor_area(annotation, scale)
    manifest = out / "manifest.json"
    if manifest.is_file():
        row.rejection = main_rejection(json.loads(manifest.read_text()).get("counters", {}))
        samples = list(iter_samples(str(out)))
        row.written = len(samples)
        views = [view for sample in samples for view in sample.views]
        if views:
            for key, value in view_measures(views, open_scene(blend), scale).items():
                setattr(row, key, value)
    if sheets is not None:
        _keep_sheets(repo, row, annotation_file.with_suffix(".png"), out, sheets)
    return row


def _keep_sheets(repo: Path, row: Row, preview: Path, out: Path, sheets: Path) -> None:
    """Copy the annotation preview and write the contact sheet of what was written into ``sheets``."""
    sheets.mkdir(parents=True, exist_ok=True)
    if preview.is_file():
        shutil.copy(preview, sheets / f"{row.scene}-annotation.png")
    if row.written:
        made = demon_data(repo, "preview", out, "--out", sheets / f"{row.scene}-pairs.png", "--n", row.written)
        if made.returncode:
            row.notes.append(f"preview: {last_line(made)}")


def _share(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.0f}%"


def table(rows: list[Row]) -> str:
    lines = ["| scene | written | exit | median shared | close-ups | span x2 | floor m^2 | main rejection | s |",
             "| --- | ---: | --- | ---: | ---: | ---: | ---: | --- | ---: |"]
    for row in rows:
        shared = "-" if row.shared is None else f"{row.shared:.2f}"
        floor = "-" if row.floor is None else f"{row.floor:.2f}"
        lines.append(f"| {row.scene} | {row.written} of {row.asked} | {row.status} | {shared} | "
                     f"{_share(row.close_ups)} | {_share(row.spans)} | {floor} | {row.rejection or '-'} | "
                     f"{row.seconds:.0f} |")
    notes = [f"- {row.scene}: {note}" for row in rows for note in row.notes]
    return "\n".join(lines + ([""] + notes if notes else []))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repo", type=Path, default=HERE, help="the checkout whose commands run (default: this one)")
    parser.add_argument("--scenes", type=Path, default=REAL_SCENES, help=f"folders of scenes (default {REAL_SCENES})")
    parser.add_argument("--only", nargs="+", default=None, help="scene folders to run (default: all)")
    parser.add_argument("--blend", type=Path, nargs="+", default=[], help="further .blend files")
    parser.add_argument("--pairs", type=int, default=8, help="pairs asked per scene (default 8)")
    parser.add_argument("--size", default="128x96", help="render size (default 128x96)")
    parser.add_argument("--sheets", type=Path, default=None, help="folder for the previews and contact sheets")
    parser.add_argument("--save", type=Path, default=None, help="also write the table (Markdown) here")
    args = parser.parse_args(argv)
    folders = sorted(p for p in args.scenes.iterdir() if p.is_dir() and (args.only is None or p.name in args.only))
    blends = [scene_file(folder) for folder in folders] + list(args.blend)
    rows = []
    with tempfile.TemporaryDirectory(prefix="realscenes-") as work:
        for blend in blends:
            rows.append(measure(args.repo.resolve(), blend, args.pairs, args.size, Path(work), args.sheets))
            print(f"{rows[-1].scene}: {rows[-1].written} of {rows[-1].asked} pairs, {rows[-1].seconds:.0f} s", flush=True)
    text = table(rows)
    print(text)
    if args.save:
        args.save.parent.mkdir(parents=True, exist_ok=True)
        args.save.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
