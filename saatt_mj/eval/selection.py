"""The suite-selection flags, one set for every command that runs a suite (eval, fidelity).

``--suite``, ``--scenarios``, ``--methods``, ``--seeds``, ``--hypotheses``, ``--llm``
(and ``--llm-cache``) and ``--params``: each overrides the suite file's field of the same
name (:func:`saatt_mj.eval.suite.resolve` validates them). The lists in the help text are
read from the registries and the shipped files, so they are never stale.
"""

from __future__ import annotations

import argparse
from typing import Any


def choices() -> dict[str, str]:
    """What --help lists: registered names and the shipped suites and scenarios."""
    from saatt_mj import registry
    from saatt_mj.paths import suites_dir
    from saatt_mj.scenarios import available

    return {
        "backends": "|".join(registry.world_names()),
        "suites": ", ".join(sorted(f.stem for f in suites_dir().glob("*.toml"))),
        "methods": ", ".join(registry.method_names()),
        "sources": ", ".join(registry.source_names()),
        "scenarios": ", ".join(available()),
    }


def add_selection_flags(
    p: argparse.ArgumentParser, c: dict[str, str] | None = None, *, llm_cache: bool = True
) -> None:
    """Add the suite-selection flags to ``p`` (``c``: :func:`choices`, computed if None)."""
    c = c or choices()
    p.add_argument(
        "--suite",
        default="paper",
        metavar="NAME|PATH",
        help=f"suite name in eval/ ({c['suites']}) or a suite TOML file (default: paper)",
    )
    p.add_argument(
        "--scenarios",
        metavar="LIST",
        help=f"comma list of scenario names from tasks/ ({c['scenarios']}) and/or scenario "
        "TOML paths (default: the suite's)",
    )
    p.add_argument(
        "--methods",
        metavar="LIST",
        help=f"comma list of {c['methods']}, or module:Class of a planner from outside the "
        "package (docs/extending.md) (default: the suite's)",
    )
    p.add_argument(
        "--seeds", metavar="SPEC", help="seeds: 0-29, 0,3,5 or 0-4,10 (default: the suite's)"
    )
    p.add_argument(
        "--hypotheses",
        metavar="SOURCE",
        help=f"hypothesis source of the methods that use one: {c['sources']} (oracle: the "
        "layout's truth) (default: the suite's)",
    )
    p.add_argument(
        "--llm",
        metavar="MODEL",
        help="LLM for --hypotheses llm: trained (the committed LoRA adapter; the paper, quick "
        "and extended suites' choice), base (SmolLM2-135M with the few-shot prompt; used when "
        "neither this flag nor the suite names one), or a path (model directory, .gguf, "
        "adapter) (default: the suite's)",
    )
    from saatt_mj.hypotheses.llm.loader import DTYPE_CHOICES

    p.add_argument(
        "--llm-dtype",
        choices=DTYPE_CHOICES,
        help="the LLM's dtype: auto (bfloat16 where the CPU multiplies it natively, AMX or "
        "AVX512-BF16, else float32, about 3x faster there) (default: the suite's, else auto)",
    )
    if llm_cache:
        p.add_argument("--llm-cache", metavar="DIR", help="cache folder for the LLM source")
    p.add_argument(
        "--params",
        metavar="FILE.toml",
        help="parameter overrides, nested tables as in saatt_mj.params "
        "(e.g. [rollout] horizon_steps = 20)",
    )


def selection(args: argparse.Namespace) -> dict[str, Any]:
    """The flags' values as keyword arguments of :func:`saatt_mj.eval.suite.resolve`."""
    out = {
        "scenarios": args.scenarios,
        "methods": args.methods,
        "seeds": args.seeds,
        "hypotheses": args.hypotheses,
        "llm": args.llm,
        "llm_dtype": getattr(args, "llm_dtype", None),
        "params_file": args.params,
    }
    if hasattr(args, "llm_cache"):
        out["llm_cache"] = args.llm_cache
    return out
