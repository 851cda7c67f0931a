"""Sets loaded with Hugging Face ``datasets``, every member and every ``meta.json`` key kept.

``datasets``' ``webdataset`` builder infers a set's columns from the first 5 samples of its
first shard and drops what later samples hold beyond them: the members of a mixture's other
writers (``depth2``, ``normals1``, ``image3`` of N-view samples) and the ``meta.json`` keys
that differ per sample (``extra.source_files`` names each sample's files). :func:`features`
reads every sample's member names and ``meta.json`` once and gives the columns of all of
them, which the builder then fills (a member or key a sample lacks is None);
:func:`load_dataset` passes them. docs/publishing.md ("Hugging Face datasets").
"""

from __future__ import annotations

import json

from .reader import raw_dataset, resolve_shards

#: Columns the builder adds to every row.
ROW_FIELDS = ("__key__", "__url__")
#: How many ``meta.json`` objects are typed together before their schema joins the set's.
BATCH = 256


def features(spec):
    """The ``datasets.Features`` of every member and ``meta.json`` field of the spec's samples:
    images as ``Image``, EXR maps as ``binary`` (``demon_data.codecs.decode_depth`` reads
    depth), ``meta.json`` as the union of every sample's object."""
    import datasets
    import pyarrow as pa

    names: set[str] = set()
    schema, batch = pa.schema([]), []
    for record in raw_dataset(spec):
        names.update(name for name in record if not name.startswith("__"))
        batch.append({"meta.json": json.loads(record["meta.json"])})
        if len(batch) == BATCH:
            schema, batch = _joined(schema, batch), []
    schema = _joined(schema, batch)
    meta = datasets.Features.from_arrow_schema(schema)["meta.json"]
    columns = {name: _column(name, meta) for name in sorted(names)}
    return datasets.Features({**columns, **{name: datasets.Value("string") for name in ROW_FIELDS}})


def _joined(schema, metas: list[dict]):
    import pyarrow as pa

    if not metas:
        return schema
    return pa.unify_schemas([schema, pa.Table.from_pylist(metas).schema], promote_options="permissive")


def _column(name: str, meta):
    import datasets

    from ..sample import IMAGE_EXTENSIONS

    extension = name.rsplit(".", 1)[-1]
    if name == "meta.json":
        return meta
    return datasets.Image() if extension in IMAGE_EXTENSIONS else datasets.Value("binary")


def load_dataset(spec, split: str = "train", **options):
    """The spec's samples as a ``datasets.Dataset`` through the library's own ``webdataset``
    builder, with the :func:`features` of the whole set (``options`` go to
    ``datasets.load_dataset``: ``cache_dir``, ``streaming``, ...)."""
    import datasets

    return datasets.load_dataset("webdataset", data_files={split: resolve_shards(spec)}, split=split,
                                 features=features(spec), **options)
