"""``python -m sim_host.figures KIND ...``: see :mod:`sim_host.figures.plots`."""

import sys

from .plots import main

sys.exit(main())
