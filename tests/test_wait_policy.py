"""OpenMP wait policy: passive for the suites, libgomp's default for training, the user's
choice kept (saatt_mj/__init__.py, saatt_mj/train.py)."""

import os
import subprocess
import sys

import pytest

PROBE = "import os, {mod}; print(os.environ.get('OMP_WAIT_POLICY', '<unset>'))"


def _policy(mod: str, env_value: str | None) -> str:
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    if env_value is not None:
        env["OMP_WAIT_POLICY"] = env_value
    out = subprocess.run(
        [sys.executable, "-c", PROBE.format(mod=mod)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return out.stdout.strip().splitlines()[-1]


@pytest.mark.parametrize(
    ("mod", "env_value", "expected"),
    [
        ("saatt_mj", None, "PASSIVE"),
        ("saatt_mj.train", None, "<unset>"),
        ("saatt_mj", "ACTIVE", "ACTIVE"),
        ("saatt_mj.train", "PASSIVE", "PASSIVE"),
    ],
)
def test_wait_policy_for_suites_training_and_the_user(mod, env_value, expected):
    assert _policy(mod, env_value) == expected
