"""``python -m dpefe``: the ``dpefe`` command."""

import sys

from ._src.cli import main

sys.exit(main())
