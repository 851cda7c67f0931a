"""``demon-data view``: a set in 3D, as a Rerun recording."""

from __future__ import annotations

from pathlib import Path

from .common import bounded, count, non_negative

percent = bounded(int, 1, 100)


def register(subparsers):
    parser = subparsers.add_parser(
        "view",
        help="Rerun recording of a set: cameras in 3D, images, depth, points, samples and decisions",
        description="Write a Rerun recording (.rrd) of one or more sets: every camera with its pose and K in "
        "one world per scene or sequence, each view's image and depth and the points its depth lifts to, "
        "a line from each sample's key camera to its source cameras with the sample's scores, and, with "
        "--decisions, every candidate the writer judged (kept or rejected with its reason). Open it with "
        "`rerun SET.rrd`, or pass --spawn or --serve. Needs Rerun: pip install 'demon-data[view]'.",
    )
    parser.add_argument("sets", nargs="+", metavar="SET",
                        help="shard directory (with manifest.json), brace pattern, glob or URL")
    parser.add_argument("--out", type=Path, required=True, help="recording to write (.rrd)")
    parser.add_argument("--decisions", type=Path, metavar="FILE.jsonl",
                        help="a writer's --decisions file: every candidate with its decision and reason")
    parser.add_argument("--max-samples", type=count, default=None, metavar="N", help="at most N samples (default: all)")
    parser.add_argument("--scene", metavar="PATTERN",
                        help="only scenes matching this glob (on the scene's name or on SOURCE/SCENE)")
    parser.add_argument("--points", type=non_negative, default=5000, metavar="N",
                        help="points lifted per view with depth (default 5000; 0: none)")
    parser.add_argument("--jpeg-quality", type=percent, default=90, metavar="Q",
                        help="images stored as JPEG of this quality (default 90)")
    parser.add_argument("--lossless", action="store_true", help="images stored as they are, not as JPEG")
    viewer = parser.add_mutually_exclusive_group()
    viewer.add_argument("--spawn", action="store_true", help="then open the recording in Rerun's viewer")
    viewer.add_argument("--serve", type=bounded(int, 1, 65535), metavar="PORT",
                        help="then serve it to a browser with Rerun's web viewer on PORT (until interrupted)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def run(args) -> int:
    import itertools
    import os

    from tqdm import tqdm

    from ..errors import InputError
    from ..inspection.rerun_view import SetRecording, decision_lines, import_rerun, scene_selected
    from ..shards.atomic import temporary_path
    from ..shards.reader import iter_samples, manifest_of, resolve_shards

    if args.out.suffix.lower() != ".rrd":
        raise InputError(f"{args.out}: a Rerun recording is an .rrd file; give --out an .rrd name")
    rr = import_rerun()
    for spec in args.sets:
        resolve_shards(spec)  # a set that names no shards is its one-line error before any output
    total = _listed_samples(args.sets, manifest_of)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    temporary = temporary_path(args.out, ".part")
    stream = rr.RecordingStream("demon-data", recording_id=str(args.out.resolve()))
    stream.save(str(temporary))
    recording = SetRecording(rr, stream, args.points, None if args.lossless else args.jpeg_quality)
    samples = (sample for spec in args.sets for sample in iter_samples(spec) if scene_selected(sample, args.scene))
    try:
        limit = min(filter(None, (total, args.max_samples)), default=None)
        with tqdm(total=limit, unit="sample", desc="view", disable=args.quiet, dynamic_ncols=True) as bar:
            for index, sample in enumerate(itertools.islice(samples, args.max_samples)):
                recording.log_sample(index, sample)
                bar.update()
        if args.decisions is not None:
            for index, line in enumerate(decision_lines(args.decisions)):
                recording.log_decision(index, line)
        stream.flush()
        stream.disconnect()
        if not recording.summary.samples:
            raise InputError(f"{' '.join(args.sets)}: no samples" + (f" of a scene matching {args.scene}" if args.scene else ""))
        os.replace(temporary, args.out)
    finally:
        temporary.unlink(missing_ok=True)
    print(_summary_line(args.out, recording.summary))
    return _open(args)


def _listed_samples(sets, manifest_of) -> int | None:
    """How many samples the sets' manifests list (for the progress bar); None where one has none."""
    manifests = [manifest_of(spec) for spec in sets]
    if any(manifest is None for manifest in manifests):
        return None
    return sum(shard["samples"] for manifest in manifests for shard in manifest["shards"])


def _summary_line(out, summary) -> str:
    from .common import plural

    line = (f"wrote {out}: {plural(summary.samples, 'sample')} in {plural(summary.scenes, 'scene')}, "
            f"{plural(summary.cameras, 'camera')}, {plural(summary.points, 'point')}")
    if summary.decisions:
        line += (f", {plural(summary.decisions, 'decision')} ({summary.rejected} rejected, "
                 f"{summary.drawn_decisions} drawn with their cameras)")
    return line


def _open(args) -> int:
    """Start Rerun's viewer on the written recording where asked (its own process)."""
    import subprocess
    import sys

    if args.spawn:
        subprocess.Popen([sys.executable, "-m", "rerun", str(args.out)], start_new_session=True)
        print(f"opened {args.out} in Rerun's viewer")
    elif args.serve:
        print(f"serving {args.out} at http://localhost:{args.serve} (Ctrl-C to stop)")
        try:
            return subprocess.call([sys.executable, "-m", "rerun", "--serve-web", "--web-viewer-port",
                                    str(args.serve), str(args.out)])
        except KeyboardInterrupt:
            return 0
    return 0
