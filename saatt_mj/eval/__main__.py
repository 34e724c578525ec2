"""``python -m saatt_mj.eval`` (see saatt_mj.eval.cli)."""

import sys

from saatt_mj.eval.cli import main

if __name__ == "__main__":
    sys.exit(main())
