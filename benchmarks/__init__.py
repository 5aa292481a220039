"""Benchmark scripts behind docs/benchmarks.md (benchmarks/README.md): each runs as a script
(``python benchmarks/bench_transfer.py``) and writes a JSON file that
``python -m tools.write_benchmarks_doc`` turns into the page."""
