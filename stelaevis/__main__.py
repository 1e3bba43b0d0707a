import sys

from stelaevis.cli import main

sys.exit(main())
