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
    # Foot pitch relative to the shank that the gait asks for (rad): the model's ankle
    # range (-50 to 20 deg) less a few degrees of margin.
    ankle_range_rad: tuple[float, float] = (math.radians(-45.0), math.radians(16.0))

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

    def __init__(
        self, geometry: LegGeometry | None = None, params: GaitParams | None = None
    ) -> None:
        self.geometry = geometry or LegGeometry()
        self.params = params or GaitParams()
        self._offsets: dict[tuple, float] = {}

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
    def _sagittal(
        self, phase: float, step_m: float
    ) -> tuple[float, float, float, float | None, float]:
        """One leg at ``phase``: ankle (x, z) relative to the hip line, toe-up angle, and
        the planted pivot (its x on the floor, None in swing) with its x in the foot frame."""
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
        heel0 = self._heel_offset(step_m, ankle_hs, ankle_to)
        if phase < p.duty_factor:
            s = phase / p.duty_factor
            heel = heel0 - stride * phase
            if s < p.heel_rocker_end:
                alpha = a_hs * (1.0 - s / p.heel_rocker_end)
            elif s < p.forefoot_rocker_start:
                alpha = 0.0
            else:
                alpha = -a_to * (s - p.forefoot_rocker_start) / (1.0 - p.forefoot_rocker_start)
                ball = heel + (g.ball_x_m - g.heel_x_m)
                x, z = self._about_pivot(ball, g.ball_x_m, alpha)
                return x, z, alpha, ball, g.ball_x_m
            x, z = self._about_pivot(heel, g.heel_x_m, alpha)
            return x, z, alpha, heel, g.heel_x_m
        u = (phase - p.duty_factor) / (1.0 - p.duty_factor)
        w = _smooth(u)
        x0, z0 = heel0 + ankle_to[0], ankle_to[1]
        x1, z1 = heel0 + ankle_hs[0], ankle_hs[1]
        lift = p.swing_lift_m * k * math.sin(math.pi * u)
        return x0 + w * (x1 - x0), z0 + w * (z1 - z0) + lift, -a_to + w * (a_hs + a_to), None, 0.0

    def _heel_offset(
        self, step_m: float, ankle_hs: tuple[float, float], ankle_to: tuple[float, float]
    ) -> float:
        """Where the heel strikes relative to the hip (m): the stance placed so that the
        pelvis may be equally high over the leading ankle at heel strike and over the
        trailing one at toe-off (whose heel is up), i.e. as high as possible."""
        # the exact inputs: a rounded key returned whichever nearby step length came first,
        # so a pose depended on the episodes posed before it in the same process
        key = (step_m, ankle_hs, ankle_to)
        cached = self._offsets.get(key)
        if cached is not None:
            return cached
        g, p = self.geometry, self.params
        reach2 = (p.reach * g.leg_m) ** 2 - (g.hip_half_width_m - p.step_half_width_m) ** 2

        def height(x: float, z: float) -> float:
            return z + math.sqrt(max(reach2 - x * x, 0.0))

        lo = -0.5 * (ankle_hs[0] + ankle_to[0]) - 0.3
        hi = lo + 0.6
        for _ in range(40):  # height at heel strike falls, at toe-off rises, with the offset
            mid = 0.5 * (lo + hi)
            if height(mid + ankle_hs[0], ankle_hs[1]) > height(mid + ankle_to[0], ankle_to[1]):
                lo = mid
            else:
                hi = mid
        offset = 0.5 * (lo + hi)
        if len(self._offsets) > 4096:
            self._offsets.clear()
        self._offsets[key] = offset
        return offset

    def _about_pivot(
        self, pivot_x: float, pivot_foot_x: float, alpha: float
    ) -> tuple[float, float]:
        """Ankle (x, z) of a foot pitched toe-up ``alpha`` about a point on the floor."""
        rx, rz = _rot(alpha, pivot_foot_x, -self.geometry.ankle_height_m)
        return pivot_x - rx, -rz

    def shank_forward_rad(self, hip_z: float, ankle_x: float, ankle_z: float) -> float:
        """Sagittal forward tilt of the shank (rad, ankle ahead of knee positive) for a
        hip at (0, hip_z) and the ankle at (ankle_x, ankle_z), knee bending forward."""
        g = self.geometry
        a, b = g.thigh_m, g.shank_m
        dx, dz = ankle_x, hip_z - ankle_z
        d = min(max(math.hypot(dx, dz), 1e-6), a + b - 1e-9)
        gamma = math.atan2(dx, dz)
        psi = math.acos(max(-1.0, min(1.0, (a * a + d * d - b * b) / (2.0 * a * d))))
        knee = math.pi - math.acos(max(-1.0, min(1.0, (a * a + b * b - d * d) / (2.0 * a * b))))
        return gamma + psi - knee

    def _pelvis_height(self, ankles: np.ndarray) -> float:
        g, p = self.geometry, self.params
        reach = p.reach * g.leg_m
        heights = [p.stand_pelvis_z_m]
        for leg, side in enumerate((1.0, -1.0)):
            dy = side * g.hip_half_width_m - ankles[leg, 1]
            horizontal = ankles[leg, 0] ** 2 + dy**2
            heights.append(ankles[leg, 2] + math.sqrt(max(reach**2 - horizontal, 0.0)))
        return float(min(heights))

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
            state.stand = float(
                np.clip(state.stand + np.clip(target - state.stand, -rate, rate), 0.0, 1.0)
            )
        step = self.step_length_m(speed) if walking else 0.0
        if step > 0.0:
            state.phase = (state.phase + speed * dt_s / (2.0 * step)) % 1.0
        w = state.stand
        # A standing-in or stopping person uses the gait at the last step length it can
        # still make sense of; below walking speed the gait part has weight 0 anyway.
        gait_step = step if step > 0.0 else self.step_length_m(p.still_speed_mps)
        walk = np.zeros((2, 3))
        walk_toe = np.zeros(2)
        pivots = []
        for leg, (phase, side) in enumerate(
            ((state.phase, 1.0), ((state.phase + 0.5) % 1.0, -1.0))
        ):
            x, z, alpha, pivot, pivot_foot_x = self._sagittal(phase, gait_step)
            walk[leg] = (x, side * p.step_half_width_m, z)
            walk_toe[leg] = alpha
            pivots.append((pivot, pivot_foot_x))
        # Keep the foot pitch inside the ankle's range for the leg this pelvis height
        # gives (the heel rises earlier on long strides), re-pivoting a planted foot.
        hip_z = self._pelvis_height(walk)
        lo, hi = p.ankle_range_rad
        for leg in range(2):
            sigma = self.shank_forward_rad(hip_z, walk[leg, 0], walk[leg, 2])
            alpha = float(np.clip(walk_toe[leg], sigma + lo, sigma + hi))
            if alpha != walk_toe[leg]:
                walk_toe[leg] = alpha
                pivot, pivot_foot_x = pivots[leg]
                if pivot is not None:
                    walk[leg, 0], walk[leg, 2] = self._about_pivot(pivot, pivot_foot_x, alpha)
        stand = np.array(
            [
                [0.0, p.stand_half_width_m, g.ankle_height_m],
                [0.0, -p.stand_half_width_m, g.ankle_height_m],
            ]
        )
        ankle = (1.0 - w) * walk + w * stand
        toe_up = (1.0 - w) * walk_toe
        pelvis_z = self._pelvis_height(ankle)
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
