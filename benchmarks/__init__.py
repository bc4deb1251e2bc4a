"""Benchmarks, run on demand from the checkout (``python -m benchmarks.bench_fmu``,
``bench_native``, ``bench_campaign``): scripts that print figures, never
timed unit tests, and not part of the installed package."""
