"""``python -m saatt_mj.bench``: the benchmark JSON (the code is in :mod:`saatt_mj.benches`)."""

from saatt_mj.benches.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
