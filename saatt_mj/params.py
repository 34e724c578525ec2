"""Parameters: Table II of the paper as defaults, plus the values the paper leaves unnamed.

Every value the paper does not give is explained in ``docs/paper_mapping.md``.
Override with ``dataclasses.replace`` or :func:`params_from_dict` (e.g. from TOML).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from saatt_mj.errors import ConfigError


@dataclass(frozen=True)
class EnvironmentParams:
    """The simulated world (Table II, Environment; Experimental Setup)."""

    room_width_m: float = 10.0
    room_height_m: float = 10.0
    r_wc_m: float = 0.4
    r_ped_m: float = 0.3
    v_max_mps: float = 1.5
    omega_max_radps: float = 1.0
    dt_s: float = 0.1
    max_steps: int = 1000
    goal_tolerance_m: float = 0.5
    # MuJoCo world only: pedestrians with limbs posed by mink (issue 8) instead of one body.
    articulated_pedestrians: bool = False

    @property
    def collision_distance_m(self) -> float:
        """Centre distance below which a step counts as a collision (r_wc + r_ped)."""
        return self.r_wc_m + self.r_ped_m


@dataclass(frozen=True)
class TriggerParams:
    """LLM call scheduling, Eqs. 1-3 (``eq:trigger``, ``eq:t_periodic``, ``eq:t_risk``)."""

    t_period_steps: int = 30
    d_risk_m: float = 3.0
    dt_min_steps: int = 15
    k: int = 8
    temperature: float = 0.7
    # Beyond the paper (nav/saatt.py): a pedestrian's first reaction cue (a change of speed
    # on a course to meet the chair, hypotheses/cues.py) calls the source at once, whatever
    # dt_min says, so that no decision acts for up to dt_min steps on a reading made before
    # the reaction showed. At most one such call per pedestrian, and only for a source that
    # reads the cues (``reads_reaction_cues``: the LLM). False: the paper's trigger.
    on_reaction_cue: bool = True


@dataclass(frozen=True)
class RolloutParams:
    """Rollout scorer, Eqs. 4-7 (``eq:ped_velocity`` .. ``eq:total``)."""

    horizon_steps: int = 30
    alpha_yield: float = 0.2
    alpha_rush: float = 1.5
    d_safe_m: float = 2.0
    w_p: float = 10.0
    w_s: float = 20.0
    lambda_c: float = 50.0
    lambda_b: float = 100.0
    # Beyond the paper (its argmax is silent on ties): hypotheses whose S_total is within
    # tie_margin of the best count as equally good, and of them SAATT takes the one most of
    # the k samples gave. 0.5 points is 5 % of the goal distance in S_progress (w_p = 10)
    # or 5 cm of d_min below d_safe in S_safety (w_s = 20); a collision step (lambda_c)
    # or a bubble intrusion (lambda_b) is never within it. 0: the paper's plain argmax.
    tie_margin: float = 0.5


@dataclass(frozen=True)
class IntentThresholds:
    """d*_stop, d*_slow (clearances, m) and v*_slow (m/s) of Eq. 8 for one intent."""

    d_stop_m: float
    d_slow_m: float
    v_slow_mps: float


@dataclass(frozen=True)
class PlannerParams:
    """Rule-based motion planner, Eq. 8 (``eq:v_ref``) and Eq. 9 (``eq:bubble``)."""

    v_nom_mps: float = 1.5
    d_slow_m: float = 1.0
    d_stop_m: float = 0.6
    m_bubble_m: float = 0.3
    # Unnamed in the paper (docs/paper_mapping.md):
    yield_thresholds: IntentThresholds = IntentThresholds(1.0, 2.0, 0.5)
    rush_thresholds: IntentThresholds = IntentThresholds(0.6, 1.0, 0.75)
    m_personal_m: float = 0.15
    m_group_m: float = 0.15
    ahead_half_angle_deg: float = 90.0
    rush_lateral_offset_m: float = 1.2
    rush_active_distance_m: float = 3.0
    rush_prediction_s: float = 2.0
    detour_clearance_m: float = 0.3
    group_distance_m: float = 3.6
    still_speed_mps: float = 0.1
    waypoint_lookahead_m: float = 2.0
    detour_lookahead_m: float = 1.0
    # Room-aware detour (issue 13): the chair's footprint keeps this much from the walls;
    # where the walls come within tight_lane_m of the circle's outside, the detour runs at
    # the yield set's v_slow (pure pursuit drifts ~0.5 m outwards at 1.5 m/s in MuJoCo).
    wall_margin_m: float = 0.1
    tight_lane_m: float = 0.6
    # Heuristic source's grouping (issue 13): still people facing each other (each within
    # group_facing_deg of the other, or of the group centre) whose distance to the group
    # centre is at most half group_pair_distance_m plus group_size_growth_m per extra member.
    group_facing_deg: float = 60.0
    group_pair_distance_m: float = 4.2
    group_size_growth_m: float = 0.3
    # SAATT passes a lone still person in its way as it passes a group (beyond the paper,
    # whose planner only slows and stops for one): the person's personal space (r_ped +
    # m_personal) is a bubble of one for the detour, for every still pedestrian outside the
    # chosen groups that the chosen hypothesis reads as constant_velocity. False: the
    # paper's planner. The Ablation keeps the paper's planner either way.
    pass_still_people: bool = True
    # With pass_still_people, a still pedestrian read as yielding has stopped for the chair
    # and waits for it to pass (beyond the paper): SAATT passes them like any still person,
    # at the yield set's v_slow within its d_slow, and Eq. 8's stop for them is d_stop,
    # not the yield set's 1 m. False: the paper's yield thresholds, under which the chair
    # and the yielder each waited for the other until the stuck recovery.
    pass_stopped_yielders: bool = True
    # SAATT steps aside from a walker it reads as constant velocity who walks at the chair
    # (beyond the paper, nav/oncoming.py): within oncoming_half_angle_deg of straight
    # against the chair's heading, meeting it within oncoming_horizon_s, on a path that
    # passes closer than r_wc + r_ped + oncoming_margin_m. False: Eq. 8's stop only.
    step_aside_oncoming: bool = True
    # With step_aside_oncoming, a walking group the chosen hypothesis names (every member
    # walking, none read as rushing) counts as one walker as wide as the group: the chair
    # steps out of the group's way instead of holding its static bubble's detour while the
    # group walks into it (beyond the paper, nav/oncoming.py). False: members are the
    # detour's only.
    step_aside_walking_groups: bool = True
    # With step_aside_oncoming, a walker overtaking the chair (within
    # oncoming_half_angle_deg of straight behind it and of its heading, closing on it faster
    # than it drives, on a path that meets its footprint within oncoming_horizon_s) is let
    # past: the chair moves across that path and drives on, then slowly (beyond the paper,
    # nav/oncoming.py). False: Eq. 8 and the head-on step aside only.
    step_aside_overtakers: bool = True
    # SAATT overtakes a walker (a walking group the chosen hypothesis names: as one) who
    # walks the chair's way ahead of it more slowly, on a lane beside their path where
    # there is room (beyond the paper, nav/overtake.py). False: Eq. 8 behind them, and a
    # walking group's bubble as a detour round people standing still.
    overtake_slower_walkers: bool = True
    oncoming_half_angle_deg: float = 45.0
    oncoming_horizon_s: float = 4.0
    oncoming_margin_m: float = 0.3
    # Where a bubble leaves no room on either side at the d_stop clearance from its members
    # and from still bystanders (beyond the paper, nav/detour.py), SAATT passes it slowly
    # with squeeze_clearance_m between its footprint and their bodies, never entering the
    # bubble, instead of waiting before people who do not move. False: wait.
    squeeze_past_groups: bool = True
    squeeze_clearance_m: float = 0.2
    # A walking group (every member of a chosen group walking) that crosses the chair's way
    # (at detour_behind_cross_mps or more across it, 30 degrees or more from it) is passed
    # behind, on the side it comes from, where that side has room (beyond the paper,
    # nav/detour.py). False: the side the chair is on, which for a group still short of the
    # chair's line is the side it walks to: a walking group of five crossing towards a wall
    # cornered the chair there. The detour plans round where such a group will be when the
    # chair reaches it at v_nom, at most detour_predict_s ahead (0: where it is).
    detour_behind_walkers: bool = True
    detour_behind_cross_mps: float = 0.2
    detour_predict_s: float = 4.0


@dataclass(frozen=True)
class RecoveryParams:
    """Stuck detection and recovery (issue 13; beyond the paper, docs/paper_mapping.md).

    The chair is stuck when it moved less than ``min_progress_m`` over the last
    ``window_s`` while not at the goal. A method with recovery on then backs off: it
    turns towards the freest direction and drives ``back_off_m`` at
    ``back_off_speed_mps`` (at most ``max_steps`` steps), then plans again. A* and SFM
    keep the paper's behaviour (no recovery) unless switched on here.
    """

    window_s: float = 5.0
    min_progress_m: float = 0.1
    back_off_m: float = 1.0
    back_off_speed_mps: float = 0.5
    max_steps: int = 40
    saatt: bool = True
    ablation: bool = True
    astar: bool = False
    sfm: bool = False


@dataclass(frozen=True)
class PursuitParams:
    """Pure pursuit, Eqs. 10-11 (``eq:omega``, ``eq:accel``)."""

    k_theta: float = 2.0
    k_v: float = 1.0
    omega_min_radps: float = -1.0
    omega_max_radps: float = 1.0
    # Unnamed in the paper: a power wheelchair's acceleration limits (m/s^2).
    a_min_mps2: float = -1.5
    a_max_mps2: float = 1.0
    # Unnamed in the paper: a waypoint more than turn_in_place_deg off the heading is
    # behind the chair, which then turns on the spot (v_ref 0) instead of driving a wide
    # arc into what is ahead of it (a start facing a wall, a goal overshot). With
    # slow_turn_deg below it, v_ref falls linearly from there to 0 at turn_in_place_deg
    # (measured and left off by default: docs/rooms.md). Both 180: Eqs. 10-11 as written.
    slow_turn_deg: float = 90.0
    turn_in_place_deg: float = 90.0


@dataclass(frozen=True)
class AStarParams:
    """A* baseline: occupancy grid and path following (all unnamed in the paper)."""

    resolution_m: float = 0.1
    ped_inflation_m: float = 0.8
    wall_inflation_m: float = 0.45
    lookahead_m: float = 1.0


@dataclass(frozen=True)
class SFMParams:
    """Social Force Model baseline, Eq. 12 (``eq:sfm``); constants unnamed in the paper."""

    goal_strength: float = 1.0
    ped_strength: float = 2.0
    ped_range_m: float = 0.5
    wall_strength: float = 1.0
    wall_range_m: float = 0.3
    subgoal_distance_m: float = 1.0
    interaction_radius_m: float = 4.0


@dataclass(frozen=True)
class Params:
    """Every parameter of one run."""

    env: EnvironmentParams = field(default_factory=EnvironmentParams)
    trigger: TriggerParams = field(default_factory=TriggerParams)
    rollout: RolloutParams = field(default_factory=RolloutParams)
    planner: PlannerParams = field(default_factory=PlannerParams)
    pursuit: PursuitParams = field(default_factory=PursuitParams)
    astar: AStarParams = field(default_factory=AStarParams)
    sfm: SFMParams = field(default_factory=SFMParams)
    recovery: RecoveryParams = field(default_factory=RecoveryParams)


# Limits of every parameter: (low, high, low excluded). docs/limits.md lists them. A
# field not listed is only checked for its type and for being finite.
_M, _S = 100.0, 1000.0  # generous bounds of a distance (m) and a weight
PARAM_LIMITS: dict[str, tuple[float, float, bool]] = {
    "env.room_width_m": (1.0, 50.0, False),
    "env.room_height_m": (1.0, 50.0, False),
    "env.r_wc_m": (0.1, 1.0, False),
    "env.r_ped_m": (0.05, 1.0, False),
    "env.v_max_mps": (0.0, 3.0, True),
    "env.omega_max_radps": (0.0, 10.0, True),
    "env.dt_s": (0.0, 1.0, True),
    "env.max_steps": (1, 100_000, False),
    "env.goal_tolerance_m": (0.0, 5.0, True),
    "trigger.t_period_steps": (1, 100_000, False),
    "trigger.d_risk_m": (0.0, _M, False),
    "trigger.dt_min_steps": (0, 100_000, False),
    "trigger.k": (1, 64, False),
    "trigger.temperature": (0.0, 5.0, False),
    "rollout.horizon_steps": (1, 1000, False),
    "rollout.alpha_yield": (0.0, 10.0, False),
    "rollout.alpha_rush": (0.0, 10.0, False),
    "rollout.d_safe_m": (0.0, _M, True),
    "rollout.w_p": (0.0, 1e6, False),
    "rollout.w_s": (0.0, 1e6, False),
    "rollout.lambda_c": (0.0, 1e6, False),
    "rollout.lambda_b": (0.0, 1e6, False),
    "rollout.tie_margin": (0.0, 1e6, False),
    "planner.v_nom_mps": (0.0, 3.0, True),
    "planner.d_slow_m": (0.0, _M, False),
    "planner.d_stop_m": (0.0, _M, False),
    "planner.m_bubble_m": (0.0, 10.0, False),
    "planner.m_personal_m": (0.0, 10.0, False),
    "planner.m_group_m": (0.0, 10.0, False),
    "planner.ahead_half_angle_deg": (0.0, 180.0, False),
    "planner.rush_lateral_offset_m": (0.0, 10.0, False),
    "planner.rush_active_distance_m": (0.0, _M, False),
    "planner.rush_prediction_s": (0.0, 60.0, False),
    "planner.detour_clearance_m": (0.0, 10.0, False),
    "planner.group_distance_m": (0.0, _M, False),
    "planner.still_speed_mps": (0.0, 3.0, False),
    "planner.waypoint_lookahead_m": (0.0, _M, True),
    "planner.detour_lookahead_m": (0.0, _M, True),
    "planner.oncoming_half_angle_deg": (0.0, 90.0, False),
    "planner.oncoming_horizon_s": (0.0, 60.0, False),
    "planner.oncoming_margin_m": (0.0, 10.0, False),
    "planner.squeeze_clearance_m": (0.0, 2.0, False),
    "planner.detour_behind_cross_mps": (0.0, 3.0, False),
    "planner.detour_predict_s": (0.0, 60.0, False),
    "pursuit.k_theta": (0.0, _S, False),
    "pursuit.k_v": (0.0, _S, False),
    "pursuit.omega_min_radps": (-10.0, 0.0, False),
    "pursuit.omega_max_radps": (0.0, 10.0, False),
    "pursuit.a_min_mps2": (-20.0, 0.0, False),
    "pursuit.slow_turn_deg": (0.0, 180.0, False),
    "pursuit.turn_in_place_deg": (0.0, 180.0, True),
    "pursuit.a_max_mps2": (0.0, 20.0, True),
    "astar.resolution_m": (0.01, 1.0, True),
    "astar.ped_inflation_m": (0.0, 10.0, False),
    "astar.wall_inflation_m": (0.0, 10.0, False),
    "astar.lookahead_m": (0.0, _M, True),
    "sfm.goal_strength": (0.0, _S, False),
    "sfm.ped_strength": (0.0, _S, False),
    "sfm.ped_range_m": (0.0, _M, True),
    "sfm.wall_strength": (0.0, _S, False),
    "sfm.wall_range_m": (0.0, _M, True),
    "sfm.subgoal_distance_m": (0.0, _M, True),
    "sfm.interaction_radius_m": (0.0, _M, False),
}
for _intent in ("yield", "rush"):
    PARAM_LIMITS[f"planner.{_intent}_thresholds.d_stop_m"] = (0.0, _M, False)
    PARAM_LIMITS[f"planner.{_intent}_thresholds.d_slow_m"] = (0.0, _M, False)
    PARAM_LIMITS[f"planner.{_intent}_thresholds.v_slow_mps"] = (0.0, 3.0, False)


def _interval(lo: float, hi: float, lo_open: bool) -> str:
    return f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"


def _checked(name: str, current: Any, value: Any) -> Any:
    """``value`` for the parameter ``name`` (default ``current``), type and range checked."""
    shown = repr(value) if len(repr(value)) <= 60 else repr(value)[:57] + "..."
    if isinstance(current, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"parameter {name} must be true or false, got {shown}")
        return value
    if isinstance(current, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"parameter {name} must be an integer, got {shown}")
    elif isinstance(current, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"parameter {name} must be a number, got {shown}")
        try:
            finite = math.isfinite(float(value))
        except OverflowError:
            finite = False
        if not finite:
            raise ConfigError(f"parameter {name} must be finite, got {shown}")
    elif isinstance(current, str):
        if not isinstance(value, str):
            raise ConfigError(f"parameter {name} must be a string, got {shown}")
        return value
    else:
        return value
    if name in PARAM_LIMITS:
        lo, hi, lo_open = PARAM_LIMITS[name]
        if (value <= lo if lo_open else value < lo) or value > hi:
            raise ConfigError(f"parameter {name} = {shown} is outside {_interval(lo, hi, lo_open)}")
    return type(current)(value)


def _replace_from_dict(obj: Any, values: dict[str, Any], where: str) -> Any:
    if not isinstance(values, dict):
        raise ConfigError(f"parameters{' ' + where.rstrip('.') if where else ''} must be a table")
    names = {f.name: f for f in dataclasses.fields(obj)}
    changes: dict[str, Any] = {}
    for key, value in values.items():
        if key not in names:
            raise ConfigError(f"unknown parameter {where}{key!r}; valid: {sorted(names)}")
        current = getattr(obj, key)
        if dataclasses.is_dataclass(current):
            if not isinstance(value, dict):
                raise ConfigError(f"parameter {where}{key} must be a table")
            changes[key] = _replace_from_dict(current, value, f"{where}{key}.")
        else:
            changes[key] = _checked(f"{where}{key}", current, value)
    return dataclasses.replace(obj, **changes)


def params_from_dict(values: dict[str, Any], base: Params | None = None) -> Params:
    """Return ``base`` (default: Table II) with the nested overrides in ``values``."""
    return _replace_from_dict(base or Params(), values, "")


def params_to_dict(params: Params) -> dict[str, Any]:
    """Plain nested dict of every parameter (for run.json and hashing)."""
    return dataclasses.asdict(params)
