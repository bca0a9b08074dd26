"""``python -m rkctl``: the same as the ``rkctl`` console script."""

import sys

from .cli import main

sys.exit(main())
