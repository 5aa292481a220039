"""``python -m swatch.cli``: the same as ``swatch``."""

import sys

from swatch.cli import main

sys.exit(main())
