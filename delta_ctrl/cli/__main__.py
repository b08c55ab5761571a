"""``python -m delta_ctrl.cli``: the same as the ``delta-ctrl`` console script."""

import sys

from . import main

sys.exit(main())
