"""Errors that the command line reports as one line instead of a traceback."""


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
