"""``python -m fokker_planck``: the command line (:func:`fokker_planck.cli.main`)."""

import sys

from fokker_planck.cli import main

sys.exit(main())
