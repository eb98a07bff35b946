"""``python -m mimoilc.cli``: the same as the ``mimoilc`` console script."""

import sys

from mimoilc.cli import main

sys.exit(main())
