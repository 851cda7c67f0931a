"""``demon-data make-demo-scenes``: a few furnished demo interiors as .blend files, with their annotations.

Writes ``OUT/<room>.blend`` (walls with windows to the sky, furniture, procedural textures,
lamps) and ``OUT/annotations/<room>.json`` holding each fresh file's sha256, so that
``demon-data render-blendswap --scenes OUT --annotations OUT/annotations`` runs at once.
Re-running overwrites both (a saved .blend's bytes need not repeat, so the sha256 is
always that of the file just written).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from tqdm import tqdm

from render import require_bpy

from ..errors import InputError


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "make-demo-scenes",
        help="write demo interiors (.blend) and their annotations for render-blendswap",
        description=__doc__.split("\n\n", 1)[1],
    )
    parser.add_argument("--out", type=Path, required=True, help="directory for the .blend files (annotations/ inside it)")
    parser.add_argument("--rooms", nargs="+", default=None, metavar="NAME", help="only these rooms (default: all)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def run(args) -> int:
    from ..hashing import sha256_of
    from ..blendswap.demo import annotation, description, rooms

    require_bpy()
    from render.blender import save_scene

    selected = rooms()
    if args.rooms:
        known = {room.name for room in selected}
        unknown = sorted(set(args.rooms) - known)
        if unknown:
            raise InputError(f"--rooms: unknown room {unknown[0]!r} (choose from {', '.join(sorted(known))})")
        selected = [room for room in selected if room.name in args.rooms]
    annotations = args.out / "annotations"
    annotations.mkdir(parents=True, exist_ok=True)
    for room in tqdm(selected, desc="demo scenes", unit="scene", disable=args.quiet):
        target = args.out / f"{room.name}.blend"
        with tempfile.TemporaryDirectory(dir=args.out, prefix=".demo-") as scratch:
            saved = save_scene(description(room), Path(scratch) / target.name)
            os.replace(saved, target)
        _write_atomically(annotations / f"{room.name}.json", annotation(room, sha256_of(target)).dumps())
    names = ", ".join(room.name for room in selected)
    print(f"{len(selected)} demo scenes ({names}) in {args.out}, annotations in {annotations}")
    return 0


def _write_atomically(path: Path, text: str) -> None:
    partial = path.with_suffix(path.suffix + ".part")
    partial.write_text(text)
    os.replace(partial, path)
