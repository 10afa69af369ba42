"""Benchmarks: scripts run by hand from the repository root, `python -m benchmarks.<name>`,
each printing its table (not tests). Their shared measurements live in jaxlm.studies; where
their data lives is jaxlm.studies.data.bench_data() (`python -m benchmarks.data` makes it)."""
