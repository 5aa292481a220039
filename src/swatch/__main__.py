import sys

from swatch.cli import main

sys.exit(main())
