"""Experiments: evaluation runs, the paper's conditions and tables as data, baselines, the report."""
