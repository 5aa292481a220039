"""Defaults shared by the CLI (which must import without torch) and the library."""

# Fine-tune steps of `transfer`, `demo` and `evaluate`: 500 is where diffuse and roughness still
# improved at the measured learning rate while a 1-MP transfer stays inside 5 minutes on 2 CPU
# cores (docs/decisions.md, docs/benchmarks.md).
DEFAULT_ITERATIONS = 500

# The largest photo swatch accepts: 16384 × 16384 px. Tiled inference keeps memory flat at any
# size, but time grows with the pixels. Image files above it are refused before decoding too,
# which also guards against decompression bombs.
MAX_PIXELS = 16384 * 16384
# The limit as messages state it.
MAX_PIXELS_LABEL = f"16384² px ({MAX_PIXELS // 10**6} MP)"
