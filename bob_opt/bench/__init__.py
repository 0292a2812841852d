"""Benchmarks behind ``bob bench ...``: each prints measured figures."""
