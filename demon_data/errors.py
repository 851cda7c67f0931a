"""Errors that the command line reports as one line instead of a traceback."""


class InputError(Exception):
    """Bad user input: a missing, unreadable or malformed file, or an invalid option.

    The message must name the offending file (and key or field where there is one);
    the CLI prints it on one line and exits with status 2.
    """
