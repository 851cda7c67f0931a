"""Errors that the command line reports as one line instead of a traceback, and the record of
the bad input a writer skipped."""


class InputError(Exception):
    """Bad user input: a missing, unreadable or malformed file, or an invalid option.

    The message must name the offending file (and key or field where there is one);
    the CLI prints it on one line and exits with status 2.
    """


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
    and keep the message among the first :data:`EXAMPLES_KEPT` examples of that counter."""
    counters[counter] += 1
    kept = examples.setdefault(counter, [])
    if len(kept) < EXAMPLES_KEPT:
        kept.append(str(error))
