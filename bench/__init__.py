"""knotlog benchmarks, each runnable as `python -m bench.<name>`; they print tables."""
