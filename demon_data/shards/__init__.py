"""WebDataset shards of pair samples: atomic writer, manifest, reader."""
