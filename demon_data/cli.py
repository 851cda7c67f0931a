"""The ``demon-data`` command line.

Each command is a module in :mod:`demon_data.commands` with ``register(subparsers)``; the
modules are found automatically, so adding a command touches no central list.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from . import __version__, commands
from .errors import InputError, one_line


class OneLineErrorParser(argparse.ArgumentParser):
    """Reports a bad option as one line (``demon-data: error: ...``, a script's own name in
    place of ``demon-data`` for the bench scripts), like every other error, instead of
    argparse's usage block; ``--help`` still shows the usage."""

    def error(self, message: str):
        self.exit(2, f"{self.prog.split()[0]}: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineErrorParser(
        prog="demon-data",
        description="Make, check and inspect training pairs for DeMoN-style depth-and-motion networks.",
    )
    parser.add_argument("--version", action="version", version=f"demon-data {__version__}")
    subparsers = parser.add_subparsers(title="commands", metavar="COMMAND", required=True)
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda module: module.name):
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        if hasattr(module, "register"):
            module.register(subparsers)
    return parser


def _one_thread_per_process() -> None:
    """Commands parallelise over worker processes; torch's own threads only oversubscribe
    the cores then (small tensors, many processes), which is many times slower."""
    import torch

    torch.set_num_threads(1)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    _one_thread_per_process()
    try:
        status = args.func(args)
    except (InputError, OSError) as error:
        print(f"demon-data: error: {one_line(error)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("demon-data: interrupted; rerun the same command to resume", file=sys.stderr)
        return 130
    return int(status or 0)


if __name__ == "__main__":
    sys.exit(main())
