"""``python -m pneutrack``: the command line."""

import sys

from pneutrack.cli import main

sys.exit(main())
