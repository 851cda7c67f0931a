"""docs/adding-a-writer.md followed to the letter: it names at most three files (the job, the
command, the test), and its worked example, those three files written into a copy of the
package and nothing else changed, is a writer: its command writes shards that read back, its
own test passes, and the registry lists it with the structure checks of
``tests/test_writers.py`` passing unedited."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PAGE = REPO / "docs" / "adding-a-writer.md"
#: What each file the page names is, by its path's pattern.
KINDS = {"job": r"demon_data/jobs/\w+\.py", "command": r"demon_data/commands/\w+\.py", "test": r"tests/test_\w+\.py"}
#: The files of tests/test_writers.py's structure checks, copied beside the example's test.
STRUCTURE_TESTS = ("conftest.py", "test_writers.py", "writer_examples.py", "realdata.py")
#: Runs the command line of argv[3:] into argv[1] and prints the samples of the set, and the
#: module and example count of the writer its manifest names, on one line; then runs the tests
#: argv[2] names (comma-separated) with pytest and exits with its status. One process for both:
#: each start imports the copied package and torch again.
MAKE_READ_BACK_AND_TEST = """
import json, sys
import pytest
from demon_data.cli import main
from demon_data.shards.reader import iter_samples
from demon_data.writers import find_writer

out, tests, argv = sys.argv[1], sys.argv[2].split(","), sys.argv[3:]
assert main([*argv, "--out", out]) == 0
writer = find_writer(json.load(open(out + "/manifest.json"))["job"]["unit"])
print("read back:", len(list(iter_samples(out))), writer.unit.__module__, len(writer.examples), flush=True)
sys.exit(pytest.main(["-q", "-p", "no:cacheprovider", "-p", "no:xdist", *tests]))
"""


def files_to_touch(text: str) -> list[str]:
    """The files of the page's numbered list (``1. **`path`**, ...``)."""
    return re.findall(r"^\d+\. \*\*`([^`]+)`", text, re.MULTILINE)


def example_files(text: str) -> dict[str, str]:
    """The worked example's files: each python block of the page, by the path its first line names."""
    blocks = re.findall(r"^```python\n(.*?)^```", text, re.MULTILINE | re.DOTALL)
    return {re.match(r"# (\S+)\n", block).group(1): block for block in blocks}


def kind_of(path: str) -> str:
    (kind,) = [kind for kind, pattern in KINDS.items() if re.fullmatch(pattern, path.replace("<", "").replace(">", ""))]
    return kind


def test_the_page_names_at_most_three_files_a_job_a_command_and_a_test():
    files = files_to_touch(PAGE.read_text())
    assert 1 <= len(files) <= 3, files
    assert [kind_of(path) for path in files] == ["job", "command", "test"]
    assert [kind_of(path) for path in example_files(PAGE.read_text())] == ["job", "command", "test"]


def _run(argv, package: Path) -> subprocess.CompletedProcess:
    environment = {**os.environ, "PYTHONPATH": os.pathsep.join([str(package), str(REPO)])}
    return subprocess.run([sys.executable, *argv], cwd=package, env=environment, capture_output=True, text=True)


@pytest.mark.slow
def test_the_worked_example_is_a_writer_with_no_other_file_changed(tmp_path):
    package = tmp_path / "package"
    shutil.copytree(REPO / "demon_data", package / "demon_data", ignore=shutil.ignore_patterns("__pycache__"))
    (package / "tests").mkdir()
    for name in STRUCTURE_TESTS:
        shutil.copy(REPO / "tests" / name, package / "tests" / name)
    files = example_files(PAGE.read_text())
    for path, code in files.items():
        assert not (package / path).exists(), f"{path}: the example would replace a file"
        (package / path).write_text(code)
    job, command, test = (next(path for path in files if kind_of(path) == kind) for kind in KINDS)

    tests = [test, "tests/test_writers.py::test_every_registered_writer_has_an_example_run",
             "tests/test_writers.py::test_every_command_that_runs_a_job_is_a_writers_or_rebuild"]
    result = _run(["-c", MAKE_READ_BACK_AND_TEST, str(tmp_path / "set"), ",".join(tests), Path(command).stem,
                   "--n", "2", "--size", "64x48", "--workers", "0", "--quiet"], package)
    read_back = [line.split()[2:] for line in result.stdout.splitlines() if line.startswith("read back:")]
    assert read_back == [["2", f"demon_data.jobs.{Path(job).stem}", "1"]], result.stderr[-3000:]
    assert result.returncode == 0, result.stdout[-3000:]
    assert "3 passed" in result.stdout
