"""Defaults shared by the CLI (which must import without torch) and the library."""

# Fine-tune steps of `transfer`, `demo` and `evaluate`: 500 is where diffuse and roughness still
# improved at the measured learning rate while a 1-MP transfer stays inside 5 minutes on 2 CPU
# cores (docs/decisions.md, docs/benchmarks.md).
DEFAULT_ITERATIONS = 500
