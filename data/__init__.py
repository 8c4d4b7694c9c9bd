"""Datasets of full-solver runs: schema, crash-safe resumable store, sweeps (local pool / Dask)."""
