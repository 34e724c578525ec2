"""Physics settings of the MuJoCo world (defaults documented in docs/physics.md)."""

from __future__ import annotations

from dataclasses import dataclass

from saatt_mj.errors import ConfigError

INTEGRATORS: tuple[str, ...] = ("implicitfast", "implicit", "Euler", "RK4")


@dataclass(frozen=True)
class PhysicsOptions:
    """Simulation settings; the defaults are the documented, tested configuration.

    Attributes:
        timestep_s: physics step (s); the 0.1 s control step must be a multiple of it.
        integrator: MuJoCo integrator name, one of :data:`INTEGRATORS`.
        drive_kv_nms: wheel velocity-servo gain (N m s/rad); None keeps the MJCF value.
        drive_torque_limit_nm: wheel torque limit (N m); None keeps the MJCF value.
        drive_filter_tau_s: first-order smoothing of the wheel-speed target (s),
            the controller's acceleration filter; None keeps the MJCF value.
        caster_jitter_rad: half-width of a uniform random initial caster swivel
            angle, drawn from the episode's ``random_state`` (0: casters trail).
        settle_s: seconds the chair settles on its tyres before t = 0 (not recorded).
        tip_limit_deg: chassis tilt from upright beyond which the chair counts as
            tipped over (the episode ends with a failure_reason).
        pedestrian_push_limit_n: most force (N) a pedestrian's walking drive exerts
            per axis when something blocks them; None keeps the MJCF value (250 N).
        pedestrian_return_s: time constant (s) with which a pushed pedestrian, once
            out of contact, walks back onto their path.
        pedestrian_return_speed_mps: the most extra speed (m/s) of that walk back.
        pedestrian_snap_m: a pedestrian out of contact and within this distance (m)
            of their script is put exactly back on it (kinematic again).
        articulated_pedestrians: pedestrians with a pelvis, torso, head, arms and legs
            posed every control step by mink (:mod:`saatt_mj.pedestrians`) instead of
            a single body; same 0.3 m footprint, same scripts.
        fused_substeps: composer runs one substep per control step and the task
            advances the other n - 1 in a single ``mj_step`` call (much less Python
            per physics step); False gives composer's plain substep loop.
    """

    timestep_s: float = 0.005
    integrator: str = "implicitfast"
    drive_kv_nms: float | None = None
    drive_torque_limit_nm: float | None = None
    drive_filter_tau_s: float | None = None
    caster_jitter_rad: float = 0.0
    settle_s: float = 0.25
    tip_limit_deg: float = 45.0
    pedestrian_push_limit_n: float | None = None
    pedestrian_return_s: float = 1.0
    pedestrian_return_speed_mps: float = 0.5
    pedestrian_snap_m: float = 0.02
    fused_substeps: bool = True
    articulated_pedestrians: bool = False

    def __post_init__(self) -> None:
        if not (self.timestep_s > 0.0):
            raise ConfigError(f"timestep_s must be positive, got {self.timestep_s!r}")
        if self.integrator not in INTEGRATORS:
            raise ConfigError(f"unknown integrator {self.integrator!r}; valid: {list(INTEGRATORS)}")
        for name in ("drive_kv_nms", "drive_torque_limit_nm", "drive_filter_tau_s"):
            value = getattr(self, name)
            if value is not None and not (value > 0.0):
                raise ConfigError(f"{name} must be positive or None, got {value!r}")
        if self.caster_jitter_rad < 0.0 or self.settle_s < 0.0:
            raise ConfigError("caster_jitter_rad and settle_s must be >= 0")
        if not (0.0 < self.tip_limit_deg < 180.0):
            raise ConfigError(f"tip_limit_deg must lie in (0, 180), got {self.tip_limit_deg!r}")
