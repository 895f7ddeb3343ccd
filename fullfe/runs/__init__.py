"""Runs of the model: one profile to files, a resumable sweep of many, on local processes or a
Dask cluster."""
