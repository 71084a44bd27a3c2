"""Shipped sweep files (``*.toml``), loaded by name with :func:`bimanual.sweeps.load_sweep`."""
