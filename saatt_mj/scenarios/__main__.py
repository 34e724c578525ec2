"""``python -m saatt_mj.scenarios``: look at scenario files before running them.

  preview SCENARIO [--seeds 0-5] [--out FILE.png]   draw the sampled layouts
  schema [--out FILE.json]                          the JSON Schema of the format
  check SCENARIO...                                 validate, one line each

SCENARIO is a name in tasks/ (``B``) or a path (``tasks/B.toml``). Exit codes: 0 done,
2 bad input (the message names the file and the field).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from saatt_mj.errors import SaattError


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m saatt_mj.scenarios",
        description="Preview, validate and describe scenario files (tasks/*.toml).",
        epilog=__doc__.split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = p.add_subparsers(dest="command", required=True)
    pr = sub.add_parser("preview", help="draw the layouts sampled for some seeds")
    pr.add_argument("scenario", help="name in tasks/ or path to a scenario TOML")
    pr.add_argument("--seeds", default="0-5", help="seeds: 0-5, 0,3,5 or 0-4,10 (default 0-5)")
    pr.add_argument("--out", type=Path, help="image file, .png or .pdf (default: <name>.png)")
    pr.add_argument("--cols", type=int, default=None, help="panels per row (default: up to 3)")
    sc = sub.add_parser("schema", help="print (or write) the JSON Schema of the scenario format")
    sc.add_argument("--out", type=Path, help="write it to this file instead of stdout")
    ck = sub.add_parser("check", help="validate scenario files (and sample 10 seeds each)")
    ck.add_argument("scenario", nargs="+")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "schema":
            from saatt_mj.scenarios.schema import schema_json

            text = schema_json()
            if args.out:
                args.out.write_text(text)
                print(f"wrote {args.out}", file=sys.stderr)
            else:
                sys.stdout.write(text)
            return 0
        from saatt_mj.scenarios import load

        if args.command == "check":
            for name in args.scenario:
                spec = load(name)
                print(f"{spec.source}: ok ({spec.name})")
            return 0
        from saatt_mj.eval.suite import parse_seeds
        from saatt_mj.scenarios.preview import preview

        spec = load(args.scenario)
        seeds = list(parse_seeds(args.seeds, "--seeds"))
        if len(seeds) > 36:
            print(f"error: --seeds: at most 36 panels, got {len(seeds)}", file=sys.stderr)
            return 2
        if args.cols is not None and args.cols < 1:
            print(f"error: --cols must be >= 1, got {args.cols}", file=sys.stderr)
            return 2
        out = args.out or Path(f"{spec.name}.png")
        if out.suffix.lower() not in (".png", ".pdf", ".svg"):
            print(f"error: --out {out}: expected a .png, .pdf or .svg file", file=sys.stderr)
            return 2
        preview(spec, seeds, out, args.cols)
        print(f"wrote {out} ({len(seeds)} layout(s) of {spec.name})", file=sys.stderr)
        return 0
    except SaattError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
