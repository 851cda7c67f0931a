"""A writer killed while it publishes to an object store (tests/test_object_store_writes.py)."""

import os
import signal
import sys

from demon_data.cli import main


def run_killing_itself_at_upload(point: str, when: int, argv: list[str]) -> None:
    """Run the command, SIGKILLing this process's group at the ``when``-th shard it publishes:
    just before its upload (``before-shard``) or just after it, before the manifest that lists
    it (``after-shard``); exit with its status."""
    from demon_data.shards.store_output import StoreOutput

    arrivals = 0
    upload = StoreOutput._upload

    def patched_upload(self, path):
        nonlocal arrivals
        if path.name.endswith(".tar"):
            arrivals += 1
            if arrivals == when and point == "before-shard":
                os.killpg(0, signal.SIGKILL)
        upload(self, path)
        if path.name.endswith(".tar") and arrivals == when:
            os.killpg(0, signal.SIGKILL)

    StoreOutput._upload = patched_upload
    sys.exit(main(argv))
