"""``python -m rkctl``: the same as the ``rkctl`` console script."""

import sys

from rkctl.cli import main

sys.exit(main())
