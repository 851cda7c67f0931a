"""Shards in other projects' layouts, for trainers that read their own (DUSt3R's: :mod:`.dust3r`)."""
