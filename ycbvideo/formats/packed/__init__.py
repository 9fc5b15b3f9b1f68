"""Packed shards: a dataset as HDF5 shards plus index.json (``layout`` the names and constants both sides
share, ``writer`` writes them, ``reader`` indexes them like a dataset root)."""
