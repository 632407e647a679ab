"""``python -m troupe`` is the ``troupe`` command."""

import sys

from troupe.cli.main import main

sys.exit(main())
