"""A compact PyTorch DeMoN (Ummenhofer et al., CVPR 2017) trained on demon-data shards.

Modules: ``layers`` and ``networks`` (the architecture), ``targets`` (ground truth from a
shard sample), ``losses``, ``metrics``, ``baseline`` (SIFT + five-point RANSAC), ``data``
(the WebDataset loader), and the entry points ``train``, ``evaluate`` and ``predict``.
"""
