"""Readers of real RGB-D video and reconstruction datasets, one module per source."""
