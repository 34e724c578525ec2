"""CLI flags: each hostile value is a one-line error (exit 2) or a clear warning (issue 11,
item 10). The cases are tests/fuzz/flag_corpus.py; accepted ones run one 5-step episode."""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
from pathlib import Path

import pytest

from saatt_mj.errors import ConfigError
from saatt_mj.eval.cli import check_flags, check_out_dir

FUZZ = Path(__file__).resolve().parent / "fuzz"


def _flag_corpus():
    spec = importlib.util.spec_from_file_location("flag_corpus", FUZZ / "flag_corpus.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["flag_corpus"] = mod
    spec.loader.exec_module(mod)
    return mod


def test_every_hostile_flag_gets_its_expected_answer(tmp_path):
    results = _flag_corpus().run(tmp_path)
    wrong = [r for r in results if r[1] != r[2]]
    assert wrong == []
    assert not (tmp_path / "runs").exists()  # --out "" no longer falls back to runs/<suite>


def test_a_scenario_path_with_spaces_loads(tmp_path):
    results = {r[0]: r for r in _flag_corpus().run(tmp_path)}
    assert results["scenario_path_with_spaces"][2] == "ran"
    assert (tmp_path / "run_scenario_path_with_spaces" / "episodes.csv").is_file()


def test_unwritable_directory_as_any_user(tmp_path, monkeypatch):
    """os.access says no (as for a read-only mount): the run is refused up front."""
    monkeypatch.setattr(os, "access", lambda path, mode: False)
    with pytest.raises(ConfigError, match="is not writable"):
        check_out_dir(str(tmp_path / "run"))


def test_workers_limit_scales_with_cores(monkeypatch):
    args = argparse.Namespace(out=None, workers=9, retry_errors=False, resume=False)
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    with pytest.raises(ConfigError, match="at most 8"):
        check_flags(args)
    args.workers = 8
    check_flags(args)
