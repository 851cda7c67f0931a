"""File digests: the sha256 a manifest records for each shard, an annotation for its .blend and
a sample's ``meta.json`` for each source file it was made from.

A leaf, so the shard writer, the sources, the annotations and the jobs hash a file the same
way without importing one another for it.
"""

from __future__ import annotations

import hashlib
from pathlib import Path


def sha256_of(path: Path, chunk: int = 1 << 20) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as file:
        while block := file.read(chunk):
            digest.update(block)
    return digest.hexdigest()
