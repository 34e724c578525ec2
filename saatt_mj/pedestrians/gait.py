"""A walking gait matched to speed: ankle targets and pelvis height over the gait cycle.

Everything is in the pedestrian's *heading frame* (origin at the pelvis centre on the
floor, x along the body yaw, y left, z up), so a walker's planted foot stays fixed on the
floor while the pelvis moves over it at the walking speed, and a turn of the body turns
the whole gait with it.

* Step length from the walk ratio (step length / step rate is nearly constant across
  speeds, Sekiya & Nagasaki 1998): ``L = sqrt(60 v WR)``, ``WR = 0.0064 m/(steps/min)``;
  cadence ``60 v / L``. 1.3 m/s gives L = 0.71 m at 110 steps/min, 0.6 m/s 0.48 m at
  75 steps/min. Each leg's cycle (one stride, 2 L) advances by ``v dt / (2 L)``, the two
  legs half a cycle apart.
* Stance for the first 60 % of each leg's cycle (duty factor, Perry & Burnfield 2010),
  with the three rockers: the heel strikes toe-up, the foot rolls flat about the
  planted heel, then the heel rises about the planted ball of the foot until toe-off.
  Swing brings the ankle forward on a minimum-jerk path with a lift for toe clearance.
* The pelvis is as high as both legs allow: at most ``reach`` (98.5 %) of the
  hip-to-ankle leg length from each ankle target, and never above the standing height.
  This gives the pelvis its up-and-down motion (lowest in double support).
* Still people (speed below ``still_speed_mps``) stand with both feet flat, ankles under
  the hips; starting and stopping blend between gait and stance over ``blend_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from saatt_mj.errors import ConfigError

BALL_FRACTION = 0.75  # metatarsal heads at 3/4 of the foot length from the heel


@dataclass(frozen=True)
class LegGeometry:
    """Leg dimensions (m) read from the compiled articulated model."""

    hip_half_width_m: float = 0.09
    thigh_m: float = 0.42875
    shank_m: float = 0.4305
    ankle_height_m: float = 0.06825
    heel_x_m: float = -0.06  # heel contact point, ahead (+) of the ankle
    ball_x_m: float = 0.135  # ball of the foot (metatarsal heads)

    @property
    def leg_m(self) -> float:
        return self.thigh_m + self.shank_m

    @staticmethod
    def from_model(model: mujoco.MjModel) -> LegGeometry:
        def body_pos(name: str) -> np.ndarray:
            return model.body_pos[model.body(name).id]

        foot = model.geom("left_foot")
        half = float(foot.size[1])  # capsule half length (along the foot x axis)
        centre_x = float(foot.pos[0])
        radius = float(foot.size[0])
        return LegGeometry(
            hip_half_width_m=float(body_pos("left_thigh")[1]),
            thigh_m=float(-body_pos("left_shin")[2]),
            shank_m=float(-body_pos("left_foot")[2]),
            ankle_height_m=float(-model.site_pos[model.site("left_sole").id][2]),
            heel_x_m=centre_x - half - radius,
            ball_x_m=centre_x - half - radius + BALL_FRACTION * 2.0 * (half + radius),
        )


@dataclass(frozen=True)
class GaitParams:
    """Gait constants; see the module docstring for their sources."""

    walk_ratio_m_per_spm: float = 0.0064
    max_step_m: float = 0.80
    duty_factor: float = 0.60
    heel_rocker_end: float = 0.12  # fraction of stance at which the foot is flat
    forefoot_rocker_start: float = 0.55  # fraction of stance at which the heel rises
    heel_strike_toe_up_rad: float = math.radians(15.0)
    toe_off_heel_up_rad: float = math.radians(35.0)
    rocker_ref_step_m: float = 0.70  # rocker angles scale with step length up to this
    swing_lift_m: float = 0.05
    step_half_width_m: float = 0.06  # ankles 0.12 m apart while walking
    stand_half_width_m: float = 0.10  # ankles 0.20 m apart while standing
    reach: float = 0.985  # pelvis height keeps hip-to-ankle below this share of the leg
    stand_pelvis_z_m: float = 0.92
    still_speed_mps: float = 0.05
    blend_s: float = 0.5
    arm_swing_rad: float = 0.35  # shoulder flexion amplitude at full step length

    def __post_init__(self) -> None:
        if not (0.0 < self.duty_factor < 1.0):
            raise ConfigError(f"duty_factor must lie in (0, 1), got {self.duty_factor!r}")
        if not (0.0 < self.heel_rocker_end < self.forefoot_rocker_start < 1.0):
            raise ConfigError(
                "need 0 < heel_rocker_end < forefoot_rocker_start < 1, got "
                f"{self.heel_rocker_end!r}, {self.forefoot_rocker_start!r}"
            )
        if not (0.5 < self.reach < 1.0):
            raise ConfigError(f"reach must lie in (0.5, 1), got {self.reach!r}")


@dataclass
class GaitState:
    """Per-pedestrian gait state: left-leg phase in [0, 1) and standing weight in [0, 1]."""

    phase: float = 0.0
    stand: float = 1.0
    started: bool = False


@dataclass(frozen=True)
class GaitTargets:
    """Targets for one control step, in the heading frame.

    ankle: (2, 3) left, right ankle-joint centres (m); toe_up: (2,) foot pitch (rad,
    toe up positive); pelvis_z: pelvis-centre height (m); arm: (2,) left, right shoulder
    flexion for the arm swing (rad); step_m and cadence_spm describe the gait.
    """

    ankle: np.ndarray
    toe_up: np.ndarray
    pelvis_z: float
    arm: np.ndarray
    step_m: float
    cadence_spm: float
    stand: float


def _rot(angle: float, x: float, z: float) -> tuple[float, float]:
    c, s = math.cos(angle), math.sin(angle)
    return x * c - z * s, x * s + z * c


def _smooth(u: float) -> float:
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


class Gait:
    """Gait generator shared by all pedestrians (their state lives in :class:`GaitState`)."""

    def __init__(self, geometry: LegGeometry | None = None, params: GaitParams | None = None) -> None:
        self.geometry = geometry or LegGeometry()
        self.params = params or GaitParams()

    # ------------------------------------------------------------------ speed laws
    def step_length_m(self, speed_mps: float) -> float:
        """Step length (m) at ``speed_mps`` from the walk ratio, capped at ``max_step_m``."""
        v = max(float(speed_mps), 0.0)
        return min(math.sqrt(60.0 * v * self.params.walk_ratio_m_per_spm), self.params.max_step_m)

    def cadence_spm(self, speed_mps: float) -> float:
        """Steps per minute at ``speed_mps``."""
        step = self.step_length_m(speed_mps)
        return 60.0 * speed_mps / step if step > 0.0 else 0.0

    # ------------------------------------------------------------------ sagittal leg
    def _sagittal(self, phase: float, step_m: float) -> tuple[float, float, float]:
        """Ankle (x, z) relative to the hip line and toe-up angle at ``phase`` of one leg."""
        g, p = self.geometry, self.params
        stride = 2.0 * step_m
        k = min(1.0, step_m / p.rocker_ref_step_m)
        a_hs, a_to = k * p.heel_strike_toe_up_rad, k * p.toe_off_heel_up_rad
        sole = -g.ankle_height_m
        # Ankle relative to the planted heel at heel strike, and to the planted ball at toe-off.
        hs_x, hs_z = _rot(a_hs, g.heel_x_m, sole)
        to_x, to_z = _rot(-a_to, g.ball_x_m, sole)
        ankle_hs = (-hs_x, -hs_z)  # heel at x = 0
        ankle_to = (-p.duty_factor * stride + (g.ball_x_m - g.heel_x_m) - to_x, -to_z)
        heel0 = -0.5 * (ankle_hs[0] + ankle_to[0])  # centre the stance under the hip
        if phase < p.duty_factor:
            s = phase / p.duty_factor
            heel = heel0 - stride * phase
            if s < p.heel_rocker_end:
                alpha = a_hs * (1.0 - s / p.heel_rocker_end)
                rx, rz = _rot(alpha, g.heel_x_m, sole)
                return heel - rx, -rz, alpha
            if s < p.forefoot_rocker_start:
                return heel - g.heel_x_m, -sole, 0.0
            alpha = -a_to * (s - p.forefoot_rocker_start) / (1.0 - p.forefoot_rocker_start)
            ball = heel + (g.ball_x_m - g.heel_x_m)
            rx, rz = _rot(alpha, g.ball_x_m, sole)
            return ball - rx, -rz, alpha
        u = (phase - p.duty_factor) / (1.0 - p.duty_factor)
        w = _smooth(u)
        x0, z0 = heel0 + ankle_to[0], ankle_to[1]
        x1, z1 = heel0 + ankle_hs[0], ankle_hs[1]
        lift = p.swing_lift_m * k * math.sin(math.pi * u)
        return x0 + w * (x1 - x0), z0 + w * (z1 - z0) + lift, -a_to + w * (a_hs + a_to)

    # ------------------------------------------------------------------ one step
    def advance(self, state: GaitState, speed_mps: float, dt_s: float) -> GaitTargets:
        """Advance ``state`` by ``dt_s`` at ``speed_mps`` and return the new targets."""
        g, p = self.geometry, self.params
        speed = max(float(speed_mps), 0.0)
        walking = speed >= p.still_speed_mps
        if not state.started:
            state.stand = 0.0 if walking else 1.0
            state.started = True
        else:
            rate = dt_s / p.blend_s if p.blend_s > 0 else 1.0
            target = 0.0 if walking else 1.0
            state.stand = float(np.clip(state.stand + np.clip(target - state.stand, -rate, rate), 0.0, 1.0))
        step = self.step_length_m(speed) if walking else 0.0
        if step > 0.0:
            state.phase = (state.phase + speed * dt_s / (2.0 * step)) % 1.0
        w = state.stand
        # A standing-in or stopping person uses the gait at the last step length it can
        # still make sense of; below walking speed the gait part has weight 0 anyway.
        gait_step = step if step > 0.0 else self.step_length_m(p.still_speed_mps)
        ankle = np.zeros((2, 3))
        toe_up = np.zeros(2)
        heights = []
        for leg, (phase, side) in enumerate(((state.phase, 1.0), ((state.phase + 0.5) % 1.0, -1.0))):
            x, z, alpha = self._sagittal(phase, gait_step)
            walk = np.array([x, side * p.step_half_width_m, z])
            stand = np.array([0.0, side * p.stand_half_width_m, g.ankle_height_m])
            ankle[leg] = (1.0 - w) * walk + w * stand
            toe_up[leg] = (1.0 - w) * alpha
            dy = side * g.hip_half_width_m - ankle[leg, 1]
            reach = p.reach * g.leg_m
            horizontal = ankle[leg, 0] ** 2 + dy**2
            heights.append(ankle[leg, 2] + math.sqrt(max(reach**2 - horizontal, 0.0)))
        pelvis_z = min(p.stand_pelvis_z_m, *heights)
        # Arms swing opposite to the legs: the left arm forward with the right foot.
        swing = p.arm_swing_rad * (1.0 - w) * min(1.0, gait_step / p.rocker_ref_step_m)
        half = max(0.5 * gait_step, 1e-6)
        arm = np.array(
            [
                swing * float(np.clip(ankle[1, 0] / half, -1.0, 1.0)),
                swing * float(np.clip(ankle[0, 0] / half, -1.0, 1.0)),
            ]
        )
        return GaitTargets(
            ankle=ankle,
            toe_up=toe_up,
            pelvis_z=float(pelvis_z),
            arm=arm,
            step_m=step,
            cadence_spm=self.cadence_spm(speed) if walking else 0.0,
            stand=w,
        )
