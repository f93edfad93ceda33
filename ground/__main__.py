"""``python -m ground``: the same as ``tiltrotor-ground``."""

import sys

from ground.cli import main

if __name__ == "__main__":
    sys.exit(main())
