"""Product benchmarks: latency, memory and the edge budget (run from the repository root as
``python -m bench.<name>``)."""
