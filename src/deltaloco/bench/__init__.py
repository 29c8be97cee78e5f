"""Benchmarks: ``python -m deltaloco.bench <name> [args]`` (see :data:`deltaloco.bench.__main__.BENCHMARKS`)."""
