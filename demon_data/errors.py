"""Errors that the command line reports as one line instead of a traceback, and the record of
the bad input a writer skipped."""

import contextlib
import sys


class InputError(Exception):
    """Bad user input: a missing, unreadable or malformed file, or an invalid option.

    The message must name the offending file (and key or field where there is one);
    the CLI prints it on one line and exits with status 2.
    """


def one_line(error: "InputError | OSError") -> str:
    """The line that reports ``error``: an :class:`InputError`'s message, which names the file;
    for an ``OSError`` no program expected (a full disk, a folder it cannot create), the file
    it names and why."""
    if isinstance(error, InputError):
        return str(error)
    where = f"{error.filename}: " if error.filename else ""
    return f"{where}{error.strerror or error}"


@contextlib.contextmanager
def exit_on_bad_input(prog: str):
    """Bad input in the block (an :class:`InputError` or ``OSError``) ends the program with
    ``prog: error: <one line>`` and exit status 2, as the commands do, instead of a traceback.
    For scripts beside the commands (``bench/``)."""
    try:
        yield
    except (InputError, OSError) as error:
        print(f"{prog}: error: {one_line(error)}", file=sys.stderr)
        raise SystemExit(2) from None


class Skip(InputError):
    """Bad input that a writer skips and counts (one sequence, frame, h5 group, labeled frame)
    instead of stopping; with ``--strict``, or outside a work unit, it stops the run.

    ``reason`` is the short counter name (``"no images"``); the message names the file.
    """

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


#: How many skipped files a run names per skip reason (its summary and the manifest's
#: ``skip_examples``): enough to find the pattern, few enough to stay short.
EXAMPLES_KEPT = 3


def count_skip(counters, examples: dict[str, list[str]], counter: str, error: Skip | str) -> None:
    """Count ``error`` (a :class:`Skip` or its message, which names the file) under ``counter``
    and keep the message among the first :data:`EXAMPLES_KEPT` distinct examples of that counter."""
    counters[counter] += 1
    kept = examples.setdefault(counter, [])
    if len(kept) < EXAMPLES_KEPT and str(error) not in kept:
        kept.append(str(error))


def _skip_counters(counters: dict, what: str) -> dict:
    """The ``<what> skipped: <reason>`` counters (``what``: sequences, frames, groups)."""
    return {key: value for key, value in counters.items() if key.startswith(f"{what} skipped: ")}


def _skipped(count: int, key: str, examples: dict) -> str:
    """``3 sequences: no extrinsics (first: <message naming the file>)``."""
    what, reason = key.split(" skipped: ", 1)
    first = examples.get(key)
    return f"{count} {what if count != 1 else what[:-1]}: {reason}" + (f" (first: {first[0]})" if first else "")


def skip_lines(counters: dict, examples: dict, whats: tuple[str, ...], strict_option: bool = True) -> list[str]:
    """The summary's lines on skipped input: one per skip reason, in the order of ``whats``
    (the plural nouns of the counters, ``("sequences", "frames")``), each naming the first
    file skipped; then how to find the others (and, for a command with ``--strict``, how to
    stop at the first). Empty when nothing was skipped."""
    lines = [f"skipped {_skipped(count, key, examples)}" for what in whats
             for key, count in sorted(_skip_counters(counters, what).items())]
    if lines:
        lines.append(f"bad input was skipped (the manifest names the first {EXAMPLES_KEPT} files of each "
                     "reason under skip_examples)"
                     + ("; --strict stops at the first bad file instead" if strict_option else ""))
    return lines


def nothing_usable(where, counters: dict, examples: dict, whats: tuple[str, ...]) -> str | None:
    """The one-line error of a run that found nothing usable in ``where`` (a root folder, a
    model, input files), else None.

    Nothing usable is every item of one of ``whats`` skipped (every sequence, or every frame
    of the sequences read; every h5 group); the error names the most common reason (ties:
    the first by name) and its first file. A run whose input was usable but whose candidates
    all failed the criteria is not an error: its summary says which criteria rejected them.
    """
    for what in whats:
        total, skips = counters.get(what, 0), _skip_counters(counters, what)
        if total and sum(skips.values()) >= total:
            common = max(sorted(skips), key=skips.get)
            every = f"all {total} {what}" if total != 1 else f"the one {what[:-1]}"
            return (f"{where}: nothing usable ({every} skipped); "
                    f"most common: {_skipped(skips[common], common, examples)}")
    return None
