"""Gymnasium environments (``saatt_mj/SocialNav-v0``, ``saatt_mj/SocialNavWheels-v0``).

:func:`register_envs` runs on ``import saatt_mj`` (when gymnasium is installed), so
``gymnasium.make("saatt_mj/SocialNav-v0", scenario="B", world="2d")`` works after it.
The environments themselves are imported only by ``gymnasium.make``. See
:mod:`saatt_mj.rl.env` and docs/rl.md.
"""

from __future__ import annotations

ENV_IDS = ("saatt_mj/SocialNav-v0", "saatt_mj/SocialNavWheels-v0")


def register_envs() -> None:
    """Register the environments with gymnasium (idempotent)."""
    from gymnasium.envs.registration import register, registry

    if ENV_IDS[0] not in registry:
        register(
            id=ENV_IDS[0],
            entry_point="saatt_mj.rl.env:SocialNavEnv",
            disable_env_checker=False,
        )
    if ENV_IDS[1] not in registry:
        register(id=ENV_IDS[1], entry_point="saatt_mj.rl.env:make_wheels_env")
