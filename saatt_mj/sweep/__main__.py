"""``python -m saatt_mj.sweep``."""

import sys

from saatt_mj.sweep.cli import main

sys.exit(main())
