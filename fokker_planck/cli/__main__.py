"""``python -m fokker_planck.cli``: the command line."""

import sys

from fokker_planck.cli.main import main

if __name__ == "__main__":
    sys.exit(main())
