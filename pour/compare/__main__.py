import sys

from pour.compare.cli import main

sys.exit(main())
