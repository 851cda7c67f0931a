"""demon-data: training pairs for DeMoN-style two-view depth and motion networks."""

__version__ = "0.1.0"
