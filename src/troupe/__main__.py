"""``python -m troupe`` is the ``troupe`` command."""

import sys

from troupe.cli import main

sys.exit(main())
