"""``python -m pipeline.cli``: the ``compax`` command line (as the rules run it)."""

import sys

from pipeline.cli import main

sys.exit(main())
