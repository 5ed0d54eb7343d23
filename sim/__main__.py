"""`python -m sim`: run the mock vehicle from the command line."""

import sys

from .cli.app import main

if __name__ == "__main__":
    sys.exit(main())
