"""``python -m stelaevis``: the command line."""

import sys

from stelaevis.cli import main

sys.exit(main())
