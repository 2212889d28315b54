"""``python -m jaxaero.cli …`` runs the ``jaxaero`` command."""

import sys

from . import main

sys.exit(main())
