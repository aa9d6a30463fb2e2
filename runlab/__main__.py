"""``python -m runlab``: the same command-line tool as the ``runlab`` console script."""

import sys

from runlab.cli import main

sys.exit(main())
