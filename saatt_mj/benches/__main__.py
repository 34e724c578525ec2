"""``python -m saatt_mj.benches``: the same as ``python -m saatt_mj.bench``."""

from saatt_mj.benches.cli import main

raise SystemExit(main())
