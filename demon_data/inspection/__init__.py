"""Checking and looking at shards: verify, statistics, contact sheets, point clouds."""
