"""docs/adding-a-renderer.md followed to the letter: the worked example's blocks, written where
their first lines say into a copy of the package, make an engine that renders Scenes11 pairs
with grey images and the triangle ray caster's depth, and that refuses .blend scenes in one line;
no other file needs a change, and the page's file count holds."""

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from demon_data.jobs.raycasters import TriangleRayCaster
from demon_data.jobs.scenes11 import Scenes11Params, sample_unit
from demon_data.shards.reader import iter_samples

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "adding-a-renderer.md"
#: The packages a backend and its registration live in.
PACKAGES = ("demon_data", "render")


def _section(title: str) -> str:
    return PAGE.read_text().split(f"\n## {title}\n", 1)[1].split("\n## ", 1)[0]


def _files_to_touch() -> list[str]:
    """The page's numbered list of the files a new renderer touches (their bold names)."""
    return re.findall(r"^\d+\. \*\*(.+?)\*\*", _section("The files to touch"), re.M)


def _blocks() -> list[tuple[str, str, str]]:
    """``(how, path, code)`` of each block of the worked example: ``new`` for a new module,
    ``end`` for lines added at the end of an existing one, as the block's first line says."""
    blocks = []
    for code in re.findall(r"```python\n(.*?)```", _section("A worked example"), re.S):
        where = re.fullmatch(r"# (at the end of )?(\S+\.py)", code.splitlines()[0])
        assert where, f"a block's first line says where it goes: {code.splitlines()[0]!r}"
        blocks.append(("end" if where.group(1) else "new", where.group(2), code))
    return blocks


def test_a_new_renderer_is_three_files_its_test_included():
    files = _files_to_touch()
    assert len(files) == 3 and "three files, its test included" in _section("The files to touch")
    assert files[0] == "The backend" and files[2].startswith("A test")
    (new, backend, _), (end, registry, _) = _blocks()
    assert (new, end) == ("new", "end") and files[1] == f"`{registry}`"
    assert backend.startswith("demon_data/") and not (ROOT / backend).exists() and (ROOT / registry).is_file()


@pytest.fixture(scope="module")
def grey_package(tmp_path_factory) -> Path:
    """A copy of the packages with the worked example's blocks written where the page says."""
    root = tmp_path_factory.mktemp("grey")
    for package in PACKAGES:
        shutil.copytree(ROOT / package, root / package, ignore=shutil.ignore_patterns("__pycache__"))
    for how, path, code in _blocks():
        target = root / path
        if how == "new":
            assert not target.exists()
            target.write_text(code)
        else:
            target.write_text(target.read_text() + "\n" + code)
    return root


def _changed(root: Path) -> set[str]:
    """The files of ``root``'s packages that differ from the repository's, or are new there."""
    return {str(path.relative_to(root)) for package in PACKAGES for path in (root / package).rglob("*.py")
            if not (ROOT / path.relative_to(root)).is_file()
            or (ROOT / path.relative_to(root)).read_bytes() != path.read_bytes()}


#: Runs each command (a JSON list of argument lists on stdin) as ``python -m demon_data`` would, one
#: after another in this one interpreter, and prints each one's exit status and error output.
_RUN_EACH = """
import contextlib, io, json, sys
from demon_data.cli import main

runs = []
for argv in json.load(sys.stdin):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            status = main(argv)
        except SystemExit as stop:
            status = stop.code
    runs.append({"returncode": status, "stderr": err.getvalue()})
print(json.dumps(runs))
"""


def _demon_data(root: Path, *commands) -> list[dict]:
    """Each command's ``returncode`` and ``stderr``, run by the CLI of the package copy at ``root``
    in one new interpreter (it starts, and imports torch, once for all of them)."""
    run = subprocess.run([sys.executable, "-c", _RUN_EACH], cwd=root, capture_output=True, text=True, timeout=300,
                         input=json.dumps([[str(arg) for arg in argv] for argv in commands]),
                         env={**os.environ, "PYTHONPATH": str(root)})
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout)


@pytest.fixture(scope="module")
def grey_runs(grey_package, tmp_path_factory) -> dict:
    """The page's two commands run in the copy: ``render-scenes11 --engine grey`` (its output
    folder under ``"out"``) and ``render-blendswap --engine grey``."""
    out, empty = tmp_path_factory.mktemp("grey") / "out", tmp_path_factory.mktemp("no-scenes")
    scenes11, blendswap = _demon_data(
        grey_package, ["render-scenes11", "--engine", "grey", "--n", 4, "--size", "64x48", "--out", out],
        ["render-blendswap", "--scenes", empty, "--annotations", empty, "--engine", "grey", "--out", empty / "out"])
    return {"render-scenes11": scenes11, "render-blendswap": blendswap, "out": out}


@pytest.mark.slow
def test_the_worked_example_renders_grey_pairs_with_the_triangle_ray_casters_depth(grey_package, grey_runs):
    assert _changed(grey_package) == {path for _, path, _ in _blocks()}
    out, run = grey_runs["out"], grey_runs["render-scenes11"]
    assert run["returncode"] == 0, run["stderr"]
    samples = list(iter_samples(str(out)))
    assert len(samples) == 4 and all(len(sample.views) == 2 for sample in samples)
    assert all(view.image.shape == (48, 64, 3) and (view.image == 128).all() for s in samples for view in s.views)
    # The same scene and cameras, ray-cast here: the params name the grey engine, which only the copy knows.
    params = json.loads((out / "manifest.json").read_text())["job"]["params"]
    assert params["render"]["engine"] == "grey"
    params["render"]["engine"] = "cycles"  # the scene and cameras do not depend on it
    scene, _, groups = sample_unit(Scenes11Params.read(params), 0)
    caster = TriangleRayCaster()
    expected = caster.render(caster.build(scene), [group[0].camera1 for group in groups])
    assert len(groups) == 4 and all(np.isfinite(view.depth).mean() > 0.1 for view in expected)
    for sample, view in zip(samples, expected):
        assert np.array_equal(sample.views[0].depth, view.depth)


def test_the_worked_examples_engine_refuses_blend_scenes_in_one_line(grey_runs):
    run = grey_runs["render-blendswap"]
    assert run["returncode"] == 2
    assert run["stderr"] == "demon-data: error: the grey engine does not render .blend scenes; choose cycles\n"
    assert "`the grey engine does not render .blend scenes; choose cycles`" in _section("A worked example")
