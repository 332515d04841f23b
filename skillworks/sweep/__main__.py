"""``python -m skillworks.sweep``: run a sweep file (:mod:`skillworks.sweep.cli`)."""

import sys

from .cli import main

sys.exit(main())
