"""A function run as a separate command would be, without starting a new interpreter.

The process is forked from this test process's multiprocessing forkserver: a clean process
without threads, which has imported torch (through the shard writer) and the CLI once, so the
child does not import them again (about 2 s of CPU in every Python process that does).
"""

import multiprocessing
import os
import subprocess
import tempfile
from pathlib import Path

PRELOAD = ["demon_data.shards.writer", "demon_data.cli"]


def _child(function, args, environ: dict, cwd: str, stderr: str | None) -> None:
    os.setsid()
    # A command's default start method: its multiprocessing locks (tqdm's) are then not
    # registered with this test process's resource tracker, which would report those of a
    # killed child as leaked.
    multiprocessing.set_start_method("fork", force=True)
    devnull = os.open(os.devnull, os.O_RDWR)
    for fd in (0, 1, 2):
        os.dup2(devnull, fd)
    if stderr is not None:
        os.dup2(os.open(stderr, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644), 2)
    os.environ.clear()
    os.environ.update(environ)
    os.chdir(cwd)
    function(*args)


def run_forked(function, *args, timeout: float = 300, stderr: str | None = None) -> int:
    """Call ``function(*args)`` (importable by name) in a new process in its own session, as
    ``start_new_session`` starts a command, with this process's environment and working
    directory, its standard error written to the file ``stderr`` when given and its other
    output discarded; its exit status (``sys.exit``'s code, 1 after an exception, ``-9`` after
    SIGKILL)."""
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(PRELOAD)
    process = context.Process(target=_child, args=(function, args, dict(os.environ), os.getcwd(),
                                                   None if stderr is None else str(stderr)))
    process.start()
    process.join(timeout)
    if process.exitcode is None:
        process.kill()
        process.join()
        raise TimeoutError(f"{function.__name__} still running after {timeout:g} s")
    return process.exitcode


def run_forked_command(main, argv: list[str]) -> subprocess.CompletedProcess:
    """A command's ``main(argv)`` run as :func:`run_forked` runs it: its exit status and standard
    error, as a finished command's (``returncode``, ``stderr``)."""
    with tempfile.TemporaryDirectory() as folder:
        errors = Path(folder) / "stderr"
        status = run_forked(main, argv, stderr=errors)
        return subprocess.CompletedProcess(argv, status, "", errors.read_text())
