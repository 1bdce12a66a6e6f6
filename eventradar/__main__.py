"""``python -m eventradar``: the same as the ``eventradar`` command."""

import sys

from eventradar.cli import main

sys.exit(main())
