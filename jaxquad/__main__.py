"""``python -m jaxquad`` runs the command line."""

import sys

from jaxquad.cli import main

sys.exit(main())
