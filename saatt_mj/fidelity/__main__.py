"""``python -m saatt_mj.fidelity``."""

import sys

from saatt_mj.fidelity.cli import main

if __name__ == "__main__":
    sys.exit(main())
