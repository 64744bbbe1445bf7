"""``python -m dpefe``: the ``dpefe`` command."""

import sys

from .cli import main

sys.exit(main())
