"""``python -m usdrig``: the same as the ``usdrig`` command."""

import sys

from usdrig.cli import main

sys.exit(main())
