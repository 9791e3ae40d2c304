"""Experiments: evaluation runs, the paper's conditions and tables as data, the REF19 baseline, the report, the held-out acceptance."""
