"""Imports run one way, low to high: the low modules (the geometry, scene descriptions, pair
criteria, shards, the sample format and its codecs, the one-line errors, a candidate's decision
line, file hashes) import no executor, job, command, the writer registry or the CLI, neither
themselves nor through a module they import, at the top or inside a function. The imports are
read as ``test_import_cycles`` reads them."""

from __future__ import annotations

from test_import_cycles import import_graph

#: The modules (and packages, with everything under them) that sit below the writers' machinery.
LOW = ("demon_data.geometry", "demon_data.scenes", "demon_data.pairs", "demon_data.shards", "demon_data.sample",
       "demon_data.codecs", "demon_data.errors", "demon_data.decision_lines", "demon_data.hashing")
#: What runs the writers: none of the low modules may reach these.
HIGH = ("demon_data.executors", "demon_data.jobs", "demon_data.commands", "demon_data.writers", "demon_data.cli")


def _within(module: str, names) -> bool:
    return any(module == name or module.startswith(f"{name}.") for name in names)


def upward_imports(graph: dict[str, set[str]], low=LOW, high=HIGH) -> dict[str, list[str]]:
    """``{low module: a shortest chain of imports from it to a high module}`` for every low
    module that reaches one."""
    found = {}
    for start in sorted(module for module in graph if _within(module, low)):
        paths, frontier = {start: [start]}, [start]
        while frontier and start not in found:
            following = []
            for node in frontier:
                for target in sorted(graph[node] - set(paths)):
                    paths[target] = paths[node] + [target]
                    if _within(target, high):
                        found[start] = paths[target]
                        break
                    following.append(target)
                if start in found:
                    break
            frontier = following
    return found


def test_the_low_modules_import_nothing_above_them():
    graph = import_graph()
    assert all(any(_within(module, [name]) for module in graph) for name in (*LOW, *HIGH)), "a layer names no module"
    found = upward_imports(graph)
    assert not found, "upward imports: " + "; ".join(" -> ".join(chain) for chain in found.values())


def test_an_upward_import_is_found_and_named(tmp_path):
    package = tmp_path / "pkg"
    (package / "low").mkdir(parents=True)
    (package / "__init__.py").write_text("")
    (package / "low" / "__init__.py").write_text("")
    (package / "low" / "a.py").write_text("def f():\n    from ..mid import g\n")
    (package / "low" / "b.py").write_text("from . import a\n")
    (package / "mid.py").write_text("import pkg.top.run\n")
    (package / "top").mkdir()
    (package / "top" / "__init__.py").write_text("")
    (package / "top" / "run.py").write_text("")
    (package / "other.py").write_text("import pkg.top\n")
    assert upward_imports(import_graph(tmp_path, ("pkg",)), low=("pkg.low",), high=("pkg.top",)) == {
        "pkg.low.a": ["pkg.low.a", "pkg.mid", "pkg.top"],
        "pkg.low.b": ["pkg.low.b", "pkg.low.a", "pkg.mid", "pkg.top"],
    }
