"""docs/adding-a-sample-field.md to the letter: its worked example's edits, taken from the page's
code blocks and applied to a copy of the package, give a field that the page's own test finds
stored, read, verified and trained on, and change exactly the three files the page names."""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "adding-a-sample-field.md"
#: What the copy needs to import the package and run a test of it.
COPIED = ("demon_data", "demon_model", "render", "docs", "pyproject.toml")
#: A code block of the worked example and the file its paragraph begins with.
BLOCK = re.compile(r"(?<=\n\n)`([\w-]+(?:/[\w.-]+)+)`[^\n]*(?:\n[^\n]+)*\n\n```\w*\n(.*?)```", re.S)


def page_edits() -> list[tuple[str, str]]:
    """``(path, block)`` of each code block of the worked example, in page order."""
    text = PAGE.read_text()
    return BLOCK.findall(text[text.index("## Worked example"):])


def apply(path: Path, block: str) -> None:
    """A block into ``path``: the whole file where it is new; else each line not in the file
    yet inserted after the line above it, ``...`` standing for the lines between."""
    if not path.exists():
        path.write_text(block)
        return
    lines, at = path.read_text().split("\n"), -1
    for line in block.rstrip("\n").split("\n"):
        if line.strip() == "...":
            continue
        found = next((i for i in range(at + 1, len(lines)) if lines[i] == line), None)
        if found is None:
            lines.insert(at + 1, line)
            found = at + 1
        at = found
    path.write_text("\n".join(lines))


def _contents(root: Path) -> dict[str, bytes]:
    return {str(path.relative_to(root)): path.read_bytes() for path in root.rglob("*")
            if path.is_file() and "__pycache__" not in path.parts}


@pytest.mark.slow
def test_the_worked_example_adds_a_trained_field_in_three_files(tmp_path):
    copy = tmp_path / "copy"
    copy.mkdir()
    for name in COPIED:
        source = ROOT / name
        if source.is_dir():
            shutil.copytree(source, copy / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(source, copy / name)
    (copy / "tests").mkdir()
    before = _contents(copy)
    edits = page_edits()
    assert [path for path, _ in edits] == ["demon_data/sample.py", "demon_data/sample.py", "docs/conventions.md",
                                           "tests/test_confidence.py"]
    for path, block in edits:
        apply(copy / path, block)
    after = _contents(copy)
    changed = sorted(name for name in after if before.get(name) != after[name])
    assert changed == ["demon_data/sample.py", "docs/conventions.md", "tests/test_confidence.py"]
    assert "confidence{i}.exr" in (copy / "docs" / "conventions.md").read_text()
    result = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "no:xdist",
                             "tests/test_confidence.py"], cwd=copy, capture_output=True, text=True,
                            env={**os.environ, "PYTHONPATH": str(copy)})
    assert result.returncode == 0, result.stdout + result.stderr
    assert "4 passed" in result.stdout
