"""Help texts list what exists, and defaults agree with `make eval` (issue 17.6)."""

from __future__ import annotations

import argparse

from saatt_mj import registry
from saatt_mj.eval.cli import build_parser as eval_parser
from saatt_mj.fidelity.cli import build_parser as fidelity_parser
from saatt_mj.paths import suites_dir
from saatt_mj.scenarios import available


def test_eval_help_lists_every_backend_suite_method_and_scenario():
    text = " ".join(eval_parser().format_help().split())
    names = registry.world_names() + registry.method_names() + registry.source_names()
    for name in names:
        assert name in text, name
    suites = [f.stem for f in suites_dir().glob("*.toml")]
    assert {"paper", "quick", "extended"} <= set(suites)
    for name in suites + available():
        assert name in text, name


def test_fidelity_default_reuses_the_make_eval_run_as_it_is():
    """`make eval` = `python -m saatt_mj.eval --out runs/paper --resume`: fidelity's default
    config for its world under test must hash the same, so `--reuse mujoco=runs/paper` works."""
    from saatt_mj.eval.suite import load_suite, resolve
    from saatt_mj.fidelity.runs import make_config

    args = fidelity_parser().parse_args(["--reuse", "mujoco=runs/paper"])
    made = resolve(load_suite("paper"))  # what `make eval` runs
    fid = make_config(
        args.suite, args.backends.split(",")[0], hypotheses=args.hypotheses, llm=args.llm
    )
    assert fid.config_hash() == made.config_hash()
    assert fid.hypotheses == made.hypotheses == "llm"
    assert "--reuse mujoco=runs/paper" in fidelity_parser().epilog


def test_bench_help_names_its_sections():
    from saatt_mj.benches import cli

    assert "each issue names its own" not in (cli.__doc__ or "")
    parser = argparse.ArgumentParser(description=cli.__doc__)
    text = parser.format_help()
    for section in cli.SECTIONS:
        assert section in text, section
