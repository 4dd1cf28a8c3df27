"""``python -m pneutrack``: the command line.

The stop signals are taken over before the command line loads (:func:`install_early`),
so a Ctrl-C during start-up ends the command with one line instead of a traceback.
"""

import sys

from pneutrack._signals import install_early

install_early()
try:
    from pneutrack.cli import main
except KeyboardInterrupt:
    print("pneutrack: interrupted", file=sys.stderr)
    sys.exit(130)

sys.exit(main())
