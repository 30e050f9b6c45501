# Benchmarks: each writes JSON and compares against an independent reference in the same run
# (see docs/benchmarks.md). Never timing assertions in tests.
