"""``python -m saatt_mj.view PATH [--episode NAME_OR_INDEX] [--web]``."""

import sys

from saatt_mj.view.launcher import main

sys.exit(main())
