"""saatt_mj: evaluation suite for socially aware wheelchair navigation (SAATT Nav).

Boxes of the data flow (see docs/architecture.md): ``scenarios`` -> ``world2d`` / ``physics`` ->
``nav`` (+ ``hypotheses``) -> ``metrics`` -> ``recording`` -> ``eval`` -> ``fidelity``.

The suite never renders through MuJoCo, so unless ``MUJOCO_GL`` is set, dm_control is
imported without an OpenGL backend (no GLFW probing, no DISPLAY warnings). Set
``MUJOCO_GL=egl`` or ``osmesa`` to render.

OpenMP threads (torch's, libgomp) wait passively (``OMP_WAIT_POLICY=PASSIVE``) unless the
variable is set: with another CPU-bound process on the machine a spinning thread holds
a core while its partner waits for one, and an LLM call took 3.8-4.5x its quiet time
against 1.1-1.8x passive (bench ``llm_contention``, docs/llm.md). The policy does not
change how work is split, so results are the same bits. It takes effect only if
saatt_mj is imported before torch. ``python -m saatt_mj.train`` keeps libgomp's own
default: training owns the machine, and the committed adapters were trained so.
"""

import os

os.environ.setdefault("MUJOCO_GL", "disable")
# True when the wait policy below is this package's default, not the user's choice
OMP_WAIT_POLICY_DEFAULTED = "OMP_WAIT_POLICY" not in os.environ
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

__version__ = "0.1.0"


def _register_gymnasium_envs() -> None:
    """``saatt_mj/SocialNav-v0`` and ``saatt_mj/SocialNavWheels-v0`` for gymnasium.make."""
    try:
        from saatt_mj.rl import register_envs
    except ImportError:  # gymnasium not installed: nothing to register
        return
    try:
        register_envs()
    except ImportError:
        return


_register_gymnasium_envs()
