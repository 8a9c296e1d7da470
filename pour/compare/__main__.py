"""`python -m pour.compare BASE CANDIDATE` (the `pour-compare` command)."""

import sys

from pour.compare.cli import main

if __name__ == "__main__":
    sys.exit(main())
