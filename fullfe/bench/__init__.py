"""Benchmarks of the engine (``pennate bench fe``): its kernels and a sweep's wall time."""
