"""Each equation of the Method section on hand-computed cases.

Eqs. 1-3 (trigger), 4 (scaled velocities), 5-7 (scores), 8 (v_ref), 9 (bubble),
10-11 (pure pursuit), plus the rule planner's detour and lateral steering.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from saatt_mj.geometry import wrap_angle
from saatt_mj.hypotheses.base import GenerationResult, Scene
from saatt_mj.metrics import bubble_of_group
from saatt_mj.nav.planner import (
    bubble_radius,
    detour_waypoint,
    make_bubble,
    plan_detour,
    rule_plan,
    v_ref_for,
)
from saatt_mj.nav.pure_pursuit import pure_pursuit
from saatt_mj.nav.saatt import SAATTMethod, should_call
from saatt_mj.nav.scorer import progress_score, safety_score, scaled_velocity, total_score
from saatt_mj.params import Params, PursuitParams, RolloutParams, TriggerParams
from saatt_mj.types import (
    Hypothesis,
    Layout,
    Observation,
    PedestrianState,
    WheelchairState,
)

PI = math.pi
P = Params()


# ------------------------------------------------------------- Eqs. 10-11 pure pursuit
class TestPurePursuit:
    pp = PursuitParams()  # k_theta = 2, k_v = 1, omega in [-1, 1], a in [-1.5, 1.0]

    def test_table_ii_gains_and_limits(self):
        assert (self.pp.k_theta, self.pp.k_v) == (2.0, 1.0)
        assert (self.pp.omega_min_radps, self.pp.omega_max_radps) == (-1.0, 1.0)

    def test_unclipped_values(self):
        # heading 0, waypoint at bearing atan2(0.1, 1): omega = 2 * 0.0996687, a = 1 * (1.5 - 1.0)
        cmd = pure_pursuit(0.0, 0.0, 0.0, 1.0, (1.0, 0.1), 1.5, self.pp)
        assert cmd.omega == pytest.approx(2.0 * math.atan(0.1))
        assert cmd.a == pytest.approx(0.5)
        # a negative bearing turns right; decelerating a = 1.0 * (0.8 - 1.2) = -0.4
        cmd = pure_pursuit(2.0, 3.0, PI / 2, 1.2, (2.1, 4.0), 0.8, self.pp)
        assert cmd.omega == pytest.approx(2.0 * (math.atan2(1.0, 0.1) - PI / 2))
        assert cmd.omega < 0
        assert cmd.a == pytest.approx(-0.4)

    def test_angle_wrap_across_pi(self):
        # Heading just below +pi, waypoint just above -pi: the error is +0.2, not -2pi + 0.2.
        theta = PI - 0.1
        wp = (math.cos(-PI + 0.1), math.sin(-PI + 0.1))
        cmd = pure_pursuit(0.0, 0.0, theta, 0.0, wp, 0.0, self.pp)
        assert cmd.omega == pytest.approx(0.4)
        # and the mirror case: heading just above -pi, waypoint just below +pi
        theta = -PI + 0.1
        wp = (math.cos(PI - 0.1), math.sin(PI - 0.1))
        cmd = pure_pursuit(0.0, 0.0, theta, 0.0, wp, 0.0, self.pp)
        assert cmd.omega == pytest.approx(-0.4)

    def test_wrap_angle(self):
        assert wrap_angle(1.5 * PI) == pytest.approx(-0.5 * PI)
        assert wrap_angle(-1.5 * PI) == pytest.approx(0.5 * PI)
        assert wrap_angle(0.3 + 4 * PI) == pytest.approx(0.3)
        for a in np.linspace(-10, 10, 41):
            w = wrap_angle(float(a))
            assert -PI <= w <= PI
            assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-12)
            assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-12)

    def test_omega_clipped(self):
        # waypoint straight to the left: error pi/2 -> 2 * pi/2 = 3.14 -> clipped to 1
        assert pure_pursuit(0, 0, 0.0, 0, (0.0, 1.0), 0, self.pp).omega == 1.0
        assert pure_pursuit(0, 0, 0.0, 0, (0.0, -1.0), 0, self.pp).omega == -1.0
        # just behind on the right: error ~ -3.04 -> clipped to -1
        assert pure_pursuit(0, 0, 0.0, 0, (-1.0, -0.1), 0, self.pp).omega == -1.0
        # 0.5 rad error at gain 2 -> exactly the limit
        wp = (math.cos(0.5), math.sin(0.5))
        assert pure_pursuit(0, 0, 0.0, 0, wp, 0, self.pp).omega == pytest.approx(1.0)

    def test_accel_clipped(self):
        # a = 1 * (1.5 - 0) = 1.5 -> a_max = 1.0
        assert pure_pursuit(0, 0, 0, 0.0, (1, 0), 1.5, self.pp).a == self.pp.a_max_mps2
        # a = 1 * (0 - 3) = -3 -> a_min = -1.5
        assert pure_pursuit(0, 0, 0, 3.0, (1, 0), 0.0, self.pp).a == self.pp.a_min_mps2
        # custom limits are honoured
        tight = replace(
            self.pp, a_min_mps2=-0.2, a_max_mps2=0.3, omega_min_radps=-0.1, omega_max_radps=0.25
        )
        cmd = pure_pursuit(0, 0, 0, 1.0, (0, 1), 1.5, tight)
        assert (cmd.a, cmd.omega) == (0.3, 0.25)
        cmd = pure_pursuit(0, 0, 0, 1.0, (0, -1), 0.0, tight)
        assert (cmd.a, cmd.omega) == (-0.2, -0.1)


# ----------------------------------------------------------------- Eq. 4 scaled velocity
def test_scaled_velocity_eq4():
    ro = RolloutParams()
    assert scaled_velocity(1.0, -2.0, "yield", ro) == pytest.approx((0.2, -0.4))
    assert scaled_velocity(1.0, -2.0, "rush", ro) == pytest.approx((1.5, -3.0))
    assert scaled_velocity(1.0, -2.0, "constant_velocity", ro) == pytest.approx((1.0, -2.0))


# ---------------------------------------------------------------------- Eqs. 5-7 scores
class TestScores:
    ro = RolloutParams()  # h = 30, d_safe = 2, w_p = 10, w_s = 20, lambda_c = 50, lambda_b = 100

    def test_table_ii_values(self):
        ro = self.ro
        assert (ro.horizon_steps, ro.alpha_yield, ro.alpha_rush, ro.d_safe_m) == (30, 0.2, 1.5, 2.0)
        assert (ro.w_p, ro.w_s, ro.lambda_c, ro.lambda_b) == (10.0, 20.0, 50.0, 100.0)

    def test_safety_collision_branch(self):
        # 1 - 3/30 * 2 = 0.8 regardless of d_min
        assert safety_score(3, 0.1, self.ro) == pytest.approx(0.8)
        assert safety_score(3, 5.0, self.ro) == pytest.approx(0.8)
        assert safety_score(1, 0.5, self.ro) == pytest.approx(1 - 2 / 30)
        # 15 of 30 steps -> 0; more -> clamped at 0
        assert safety_score(15, 0.1, self.ro) == pytest.approx(0.0)
        assert safety_score(20, 0.1, self.ro) == 0.0

    def test_safety_near_branch(self):
        assert safety_score(0, 1.0, self.ro) == pytest.approx(0.5)
        assert safety_score(0, 0.3, self.ro) == pytest.approx(0.15)
        assert safety_score(0, 1.99, self.ro) == pytest.approx(0.995)

    def test_safety_otherwise_branch(self):
        assert safety_score(0, 2.0, self.ro) == 1.0
        assert safety_score(0, 7.5, self.ro) == 1.0
        assert safety_score(0, math.inf, self.ro) == 1.0

    def test_progress(self):
        assert progress_score(10.0, 4.0) == pytest.approx(0.6)
        assert progress_score(5.0, 0.0) == pytest.approx(1.0)
        assert progress_score(5.0, 5.0) == 0.0
        assert progress_score(4.0, 6.0) == 0.0  # moved away: clamped at 0, not -0.5

    def test_total(self):
        ro = self.ro
        # 10 * 0.6 + 20 * 0.8 - 50 * 3 - 100 * 1 = -228
        assert total_score(0.6, 0.8, 3, True, ro) == pytest.approx(-228.0)
        assert total_score(0.6, 0.8, 3, False, ro) == pytest.approx(-128.0)
        assert total_score(1.0, 1.0, 0, False, ro) == pytest.approx(30.0)
        assert total_score(0.25, 0.5, 0, True, ro) == pytest.approx(2.5 + 10 - 100)
        # safety outweighs progress: a safety loss of 0.6 costs more than a progress gain of 1
        assert total_score(0.0, 1.0, 0, False, ro) == pytest.approx(20.0)
        assert total_score(1.0, 0.4, 0, False, ro) == pytest.approx(18.0)


# ---------------------------------------------------------------------- Eq. 9 bubble
class TestBubble:
    def test_bubble_radius_pair(self):
        # 0.5 * |(0,0)-(3,4)| + 0.3 + 0.15 + 0.15 = 2.5 + 0.6
        assert bubble_radius((0, 0), (3, 4), 0.3, 0.15, 0.15) == pytest.approx(3.1)
        assert bubble_radius((1, 1), (1, 3), 0.25, 0.5, 0.0) == pytest.approx(1.75)

    def test_make_bubble_pair_matches_eq9(self):
        b = make_bubble([(7, (0.0, 0.0)), (3, (3.0, 4.0))], P)
        assert b.centre == pytest.approx((1.5, 2.0))
        assert b.radius_m == pytest.approx(
            2.5 + P.env.r_ped_m + P.planner.m_personal_m + P.planner.m_group_m
        )
        assert b.radius_m == pytest.approx(3.1)
        assert b.members == (3, 7)

    def test_make_bubble_three(self):
        # centroid (1, 1); farthest member (1, 3) at 2.0
        b = make_bubble([(0, (0.0, 0.0)), (1, (2.0, 0.0)), (2, (1.0, 3.0))], P)
        assert b.centre == pytest.approx((1.0, 1.0))
        assert b.radius_m == pytest.approx(2.6)

    def test_metrics_bubble_of_group(self):
        c, r = bubble_of_group(np.array([[0.0, 0.0], [3.0, 4.0]]), 0.3, 0.15, 0.15)
        assert c == pytest.approx([1.5, 2.0])
        assert r == pytest.approx(3.1)
        c, r = bubble_of_group(np.array([[0.0, 0.0], [2.0, 0.0], [1.0, 3.0]]), 0.3, 0.1, 0.2)
        assert c == pytest.approx([1.0, 1.0])
        assert r == pytest.approx(2.6)


# ---------------------------------------------------------------------- Eq. 8 v_ref
class TestVRef:
    def test_yield(self):
        th = P.planner.yield_thresholds  # d_stop 1.0, d_slow 2.0, v_slow 0.5
        assert v_ref_for("yield", th.d_stop_m - 0.05, P) == 0.0
        assert v_ref_for("yield", th.d_stop_m, P) == th.v_slow_mps  # not below d_stop
        assert v_ref_for("yield", 0.5 * (th.d_stop_m + th.d_slow_m), P) == th.v_slow_mps
        assert v_ref_for("yield", th.d_slow_m, P) == P.planner.v_nom_mps
        assert v_ref_for("yield", math.inf, P) == P.planner.v_nom_mps

    def test_rush(self):
        th = P.planner.rush_thresholds  # d_stop 0.6, d_slow 1.0, v_slow 0.75
        assert v_ref_for("rush", 0.5, P) == 0.0
        assert v_ref_for("rush", 0.8, P) == th.v_slow_mps
        assert v_ref_for("rush", 1.2, P) == P.planner.v_nom_mps

    def test_yield_thresholds_larger_than_rush(self):
        y, r = P.planner.yield_thresholds, P.planner.rush_thresholds
        assert y.d_stop_m >= r.d_stop_m and y.d_slow_m > r.d_slow_m

    def test_constant_velocity_and_safety_stop(self):
        assert P.planner.v_nom_mps == 1.5 and P.planner.d_stop_m == 0.6
        # constant velocity drives at v_nom down to d_stop, never slows in between
        assert v_ref_for("constant_velocity", 0.61, P) == 1.5
        assert v_ref_for("constant_velocity", 0.9, P) == 1.5
        # ... and stops below d_stop (the safety stop that every planner keeps)
        assert v_ref_for("constant_velocity", 0.59, P) == 0.0
        assert v_ref_for("constant_velocity", -0.1, P) == 0.0
        for intent in ("yield", "rush", "constant_velocity"):
            assert v_ref_for(intent, 0.3, P) == 0.0

    def test_rule_plan_uses_clearance_ahead(self):
        # chair at (5,1) facing +y; pedestrian 1.5 m ahead (centre) -> clearance 1.5 - 0.7 = 0.8
        ped = [(4, 5.0, 2.5, 0.3, 0.0, 0.0)]
        out = rule_plan(5.0, 1.0, PI / 2, (5.0, 9.0), ped, {4: "rush"}, [], False, P)
        assert out.d_ped_m == pytest.approx(0.8)
        assert out.nearest_id == 4 and out.intent == "rush"
        assert out.v_ref == P.planner.rush_thresholds.v_slow_mps
        out = rule_plan(5.0, 1.0, PI / 2, (5.0, 9.0), ped, {4: "yield"}, [], False, P)
        assert out.v_ref == 0.0  # 0.8 < yield d_stop 1.0
        out = rule_plan(5.0, 1.0, PI / 2, (5.0, 9.0), ped, None, [], False, P)
        assert out.v_ref == 1.5  # Ablation: constant velocity, 0.8 >= d_stop 0.6
        # the same pedestrian behind the chair is ignored
        behind = [(4, 5.0, 0.0, 0.3, 0.0, 0.0)]
        out = rule_plan(5.0, 1.5, PI / 2, (5.0, 9.0), behind, {4: "yield"}, [], False, P)
        assert out.nearest_id is None and out.v_ref == 1.5


# ----------------------------------------------------------- detour (Eq. 9 + planner)
def _line_distance(p, q, c):
    """Distance from point c to the infinite line through p and q."""
    (px, py), (qx, qy), (cx, cy) = p, q, c
    dx, dy = qx - px, qy - py
    return abs(dx * (cy - py) - dy * (cx - px)) / math.hypot(dx, dy)


class TestDetour:
    start, goal = (5.0, 1.0), (5.0, 9.0)

    def _pair_bubble(self, cx, cy, half=1.5):
        return make_bubble([(0, (cx - half, cy)), (1, (cx + half, cy))], P)  # radius half + 0.6

    @pytest.mark.parametrize("cx, side", [(5.2, -1.0), (4.8, +1.0)])
    def test_leaves_line_on_wheelchair_side(self, cx, side):
        # bubble centre 0.2 m right (left) of the straight line, radius 2.1: it straddles it.
        b = self._pair_bubble(cx, 5.0)
        assert b.radius_m == pytest.approx(2.1)
        wp = detour_waypoint(self.start, self.goal, [b], P)
        assert wp is not None
        # the chair (x = 5) is left (right) of the centre: the waypoint leaves the line that way
        assert (wp[0] - 5.0) * side > 0.05
        assert wp[1] > self.start[1]  # still moving forward
        assert math.dist(wp, self.start) == pytest.approx(P.planner.detour_lookahead_m)
        # the heading to the waypoint is tangent to the avoidance circle: the larger of the
        # bubble radius + clearance (2.4 m) and the radius that keeps the chair's clearance
        # from the rim members above d_stop: 1.5 + 0.3 + 0.4 + 0.6 + 0.15 = 2.95 m
        r_avoid = max(b.radius_m + P.planner.detour_clearance_m, 2.95)
        assert r_avoid == pytest.approx(2.95)
        assert _line_distance(self.start, wp, b.centre) == pytest.approx(r_avoid)
        member = (b.centre[0] + 1.5, b.centre[1])
        clearance = r_avoid - math.dist(member, b.centre) - 0.7
        assert clearance > P.planner.d_stop_m  # passing the rim member does not stop the chair

    def test_hand_computed_tangent(self):
        b = self._pair_bubble(5.2, 5.0)
        wp = detour_waypoint(self.start, self.goal, [b], P)
        # bearing to the centre: atan2(4, 0.2); tangent turns left by asin(2.95 / |(0.2, 4)|)
        bearing = math.atan2(4.0, 0.2) + math.asin(2.95 / math.hypot(0.2, 4.0))
        assert wp == pytest.approx((5.0 + math.cos(bearing), 1.0 + math.sin(bearing)))

    def test_no_detour_when_behind_or_off_line(self):
        behind = self._pair_bubble(5.0, -0.5)  # centre behind the start
        assert detour_waypoint((5.0, 2.5), self.goal, [behind], P) is None
        # centre 3 m beside the line: 3.0 >= 2.95, the straight way is clear
        off = self._pair_bubble(8.0, 5.0)
        assert detour_waypoint(self.start, self.goal, [off], P) is None
        off = self._pair_bubble(2.0, 5.0)
        assert detour_waypoint(self.start, self.goal, [off], P) is None
        # beyond the goal along the line
        beyond = self._pair_bubble(5.0, 9.0 + 2.5, half=0.5)  # avoid 0.5 + 1.45 < 2.5
        assert detour_waypoint(self.start, self.goal, [beyond], P) is None
        # the goal inside the bubble: the planner stops short at its edge (issue 13;
        # it used to switch the detour off and drive in)
        at_goal = self._pair_bubble(5.0, 8.5)
        plan = plan_detour(self.start, self.goal, [at_goal], P, (10.0, 10.0))
        assert plan is not None and plan.mode == "stop_short"

    def test_rule_plan_routes_via_detour(self):
        b = self._pair_bubble(5.2, 5.0)
        out = rule_plan(5.0, 1.0, PI / 2, self.goal, [], {}, [b], True, P)
        assert out.detour is not None and out.waypoint == out.detour
        assert out.waypoint[0] < 5.0
        out = rule_plan(5.0, 1.0, PI / 2, self.goal, [], {}, [], True, P)
        assert out.detour is None and out.waypoint == self.goal


# ------------------------------------------------------------ lateral steering under rush
class TestLateralSteering:
    goal = (5.0, 9.0)

    def _plan(self, ped, intent="rush", lateral=True):
        return rule_plan(5.0, 1.0, PI / 2, self.goal, [ped], {9: intent}, [], lateral, P)

    def test_steers_away_from_predicted_position(self):
        lead = P.planner.rush_prediction_s * P.rollout.alpha_rush  # 3 s
        # pedestrian 2 m ahead, 0.5 m left, walking right at 0.8 m/s: predicted at x = 4.5 + 2.4
        # (right of the way), so the chair steers left though the pedestrian is now on the left.
        ped = (9, 4.5, 3.0, 0.3, 0.8, 0.0)
        assert 4.5 + 0.8 * lead > 5.0
        out = self._plan(ped)
        assert out.lateral
        reach = P.planner.waypoint_lookahead_m
        off = P.planner.rush_lateral_offset_m
        assert out.waypoint == pytest.approx((5.0 - off, 1.0 + reach))
        # mirror: pedestrian right of the way, walking left -> predicted left -> steer right
        out = self._plan((9, 5.5, 3.0, 0.3, -0.8, 0.0))
        assert out.lateral
        assert out.waypoint == pytest.approx((5.0 + off, 1.0 + reach))

    def test_steering_point_stays_inside_the_walls(self):
        """Near a side wall the sideways point is pulled in by the chair's footprint."""
        room = (10.0, 10.0)
        lo = P.env.r_wc_m + P.planner.wall_margin_m
        # the chair 0.9 m from the left wall; the rusher predicted on its right: steer left
        ped = (9, 0.6, 3.0, 0.3, 0.8, 0.0)
        out = rule_plan(0.9, 1.0, PI / 2, (0.9, 9.0), [ped], {9: "rush"}, [], True, P, room)
        assert out.lateral
        assert out.waypoint[0] == pytest.approx(lo)
        free = rule_plan(0.9, 1.0, PI / 2, (0.9, 9.0), [ped], {9: "rush"}, [], True, P)
        assert free.waypoint[0] < lo  # without a room the point lies beyond the wall

    def test_steering_point_closes_in_on_a_near_goal(self):
        """Within a lookahead of the goal the sideways offset shrinks with the distance
        left (the full offset beside the goal ran the chair on past it into a wall)."""
        off, reach = P.planner.rush_lateral_offset_m, P.planner.waypoint_lookahead_m
        ped = (9, 4.5, 1.8, 0.3, 0.8, 0.0)  # ahead, predicted right of the way: steer left
        for left in (1.5, 0.8):
            goal = (5.0, 1.0 + left)
            out = rule_plan(5.0, 1.0, PI / 2, goal, [ped], {9: "rush"}, [], True, P)
            assert out.lateral
            assert out.waypoint == pytest.approx((5.0 - off * left / reach, goal[1]))

    def test_no_steering_without_rush_or_when_far_or_disabled(self):
        ped = (9, 4.5, 3.0, 0.3, 0.8, 0.0)
        for intent in ("yield", "constant_velocity"):
            out = self._plan(ped, intent)
            assert not out.lateral and out.waypoint == self.goal
        assert not self._plan(ped, lateral=False).lateral
        # clearance 4.0 - 0.7 >= rush_active_distance 3.0
        far = (9, 5.0, 5.0 + 0.7, 0.3, 0.8, 0.0)
        out = self._plan(far)
        assert not out.lateral and out.waypoint == self.goal


# ------------------------------------------------------------------- Eqs. 1-3 trigger
def _calls(distances, trigger=None):
    """Steps at which the trigger fires for a per-step min pedestrian distance profile."""
    trigger = trigger or TriggerParams()
    t_last, out = -math.inf, []
    for step, d in enumerate(distances):
        if should_call(step, t_last, d, trigger):
            out.append(step)
            t_last = step
    return out


class TestTrigger:
    def test_table_ii_values(self):
        tr = TriggerParams()
        assert (tr.t_period_steps, tr.d_risk_m, tr.dt_min_steps, tr.k) == (30, 3.0, 15, 8)

    def test_periodic_only_when_far(self):
        assert _calls([math.inf] * 100) == [0, 30, 60, 90]
        # exactly d_risk is not "below d_risk"
        assert _calls([3.0] * 100) == [0, 30, 60, 90]

    def test_risk_limited_by_dt_min(self):
        assert _calls([2.999] * 100) == [0, 15, 30, 45, 60, 75, 90]
        assert _calls([0.5] * 31) == [0, 15, 30]

    def test_mixed_profile(self):
        d = [10.0] * 140
        for k in range(40, 51):  # a close pass at steps 40-50
            d[k] = 2.0
        for k in range(110, 113):  # a brief one too soon after the last call
            d[k] = 1.0
        # 0 (first), 30 (period), 45 (risk, 15 after 30; 40-44 too soon), 75, 105 (period),
        # 110-112 too soon after 105, then 135 (period)
        assert _calls(d) == [0, 30, 45, 75, 105, 135]

    def test_risk_after_dt_min_fires_immediately(self):
        d = [10.0] * 60
        d[20] = 2.0  # 20 - 0 >= 15: fires at once, restarting the period
        assert _calls(d) == [0, 20, 50]

    def test_custom_parameters(self):
        tr = TriggerParams(t_period_steps=10, d_risk_m=1.0, dt_min_steps=4)
        d = [5.0] * 25
        d[12] = d[13] = d[14] = 0.5
        assert _calls(d, tr) == [0, 10, 14, 24]


class _CountingSource:
    name = "counting"

    def __init__(self):
        self.steps: list[int] = []

    def generate(self, scene, k, temperature, rng):
        self.steps.append(scene.obs.step)
        ids = {p.id: "constant_velocity" for p in scene.obs.pedestrians}
        return GenerationResult([Hypothesis.make(ids, [], "stub")] * k)


def test_saatt_method_calls_source_per_trigger():
    """SAATTMethod.act asks its source exactly at the trigger's steps (centre distance)."""
    src = _CountingSource()
    m = SAATTMethod(P, src)
    layout = Layout("T", 0, 10.0, 10.0, (1.0, 1.0, 0.0), (9.0, 9.0))
    m.reset(layout, np.random.default_rng(0))
    called = []
    for step in range(70):
        # pedestrian 5 m away, except 2.5 m (inside d_risk) at steps 35-40 and 46-47
        d = 2.5 if 35 <= step <= 40 or 46 <= step <= 47 else 5.0
        obs = Observation(
            step=step,
            t_s=step * 0.1,
            wheelchair=WheelchairState(1.0, 1.0, 0.0, 0.0),
            pedestrians=(PedestrianState(0, 1.0, 1.0 + d, 0.0, 0.0),),
            goal=(9.0, 1.0),
            room_width_m=10.0,
            room_height_m=10.0,
        )
        _, dec = m.act(obs)
        if dec.llm_called:
            called.append(step)
    # 0, 30 (period), 35-40 too soon (< 15 after 30), 46 (risk), next period 76 > 69
    assert called == [0, 30, 46]
    assert src.steps == called


class _CueReadingSource(_CountingSource):
    reads_reaction_cues = True  # as the LLM source: SAATT calls it when a cue shows


def _giving_way_run(params, slow_at, source=_CueReadingSource):
    """SAATTMethod over a walker heading at the still chair (at (1, 3), facing +x) from
    3.6 m off at 0.8 m/s, who from step ``slow_at`` gives way (speed x 0.7 per step).
    Returns the steps the source was called at and the call records by step."""
    src = source()
    m = SAATTMethod(params, src)
    m.reset(Layout("T", 0, 10.0, 10.0, (1.0, 3.0, 0.0), (9.0, 3.0)), np.random.default_rng(0))
    x, speed, records = 4.6, 0.8, {}
    for step in range(40):
        if step >= slow_at:
            speed *= 0.7
        x -= speed * 0.1
        obs = Observation(
            step=step,
            t_s=step * 0.1,
            wheelchair=WheelchairState(1.0, 3.0, 0.0, 0.0),
            pedestrians=(PedestrianState(0, x, 3.0, -speed, 0.0, 0.3, math.pi),),
            goal=(9.0, 3.0),
            room_width_m=10.0,
            room_height_m=10.0,
        )
        _, dec = m.act(obs)
        if dec.llm_called:
            records[step] = dec.llm_record or {}
    return src.steps, records


def test_a_reaction_cue_calls_the_source_once_at_once():
    """The paper's trigger calls at 0 and then, the walker within d_risk, 15 steps later;
    for a source that reads the cues, the reaction cue (hypotheses/cues.py: the speed
    halved within 1 s) adds one call as soon as it shows (the paper's calls before it are
    unchanged), and none for the same walker after."""
    off = replace(P, trigger=replace(P.trigger, on_reaction_cue=False))
    paper, _ = _giving_way_run(off, slow_at=18)
    steps, records = _giving_way_run(P, slow_at=18)
    cue_calls = [s for s in steps if "pedestrian 0" in records[s].get("trigger", "")]
    assert len(cue_calls) == 1
    assert paper == [0, 15, 30]
    # speed x 0.7 per step halves it within 2 steps: the cue shows at step 19 or 20
    assert 18 < cue_calls[0] <= 21
    assert [s for s in steps if s < cue_calls[0]] == [s for s in paper if s < cue_calls[0]]
    steady, _ = _giving_way_run(P, slow_at=99)  # no reaction: the paper's calls exactly
    assert steady == _giving_way_run(off, slow_at=99)[0]
    # a source that does not read the cues (the heuristic, the oracle): the paper's calls
    assert _giving_way_run(P, slow_at=18, source=_CountingSource)[0] == paper


def test_a_reaction_cue_calls_only_where_the_prompt_shows_it():
    """The trigger reads the cue over the whole memory, as the trained prompt does. A
    walker who picks up speed gradually over 2 s was not walking steadily before the
    speed-up: no reaction there, and no call, though the last two seconds alone read a
    reaction (their first second stands in for "before", and it is the speed-up's own
    start); a walker giving way calls once, at once, and the prompt shows it."""
    from types import SimpleNamespace

    from saatt_mj.hypotheses.cues import reaction_cues, scene_cues

    def speeds_slow_then_fast(k: int) -> float:
        if k <= 10:
            return 0.8
        if k <= 18:
            return 0.45  # slowed, not by half, for 0.8 s
        return min(0.8, 0.45 + 0.025 * (k - 18))  # then up again, to 0.8 by frame 32

    def speeds_giving_way(k: int) -> float:
        return 0.8 if k < 30 else 0.8 * 0.6 ** (k - 29)

    def run(speed_of) -> tuple[list[int], Scene]:
        method = SAATTMethod(P, SimpleNamespace(reads_reaction_cues=True, name="reader"))
        calls = []
        for k in range(60):
            ped = PedestrianState(0, 7.0, 3.0, -speed_of(k), 0.0, 0.3, math.pi)
            wc = WheelchairState(5.0, 3.0, 0.0, 0.0)  # 2 m ahead of the walker, facing it
            obs = Observation(k, k * 0.1, wc, (ped,), (9.0, 3.0), 10.0, 10.0)
            method._memory.append(obs)
            memory = tuple(method._memory)
            scene = Scene(obs=obs, history=memory[-31:], dt_s=0.1, memory=memory)
            if method._new_cues(obs):
                calls.append(k)
                assert scene_cues(scene).peds[0].reaction  # the prompt shows the cue
        return calls, scene

    calls, scene = run(speeds_slow_then_fast)
    assert calls == [] and scene_cues(scene).peds[0].reaction == ""
    # the two seconds to frame 40 alone read a speed-up (a window trigger called for it)
    window = scene.memory[20:41]
    cut = Scene(obs=window[-1], history=window, dt_s=0.1, memory=window)
    assert reaction_cues(cut) == {0: "sped up"}
    calls, _ = run(speeds_giving_way)
    assert calls == [31]  # the first frame the speed is at most half of 1 s before


def test_detour_from_inside_the_avoidance_ring():
    # chair 2.01 m from the centre of a 2.1 m bubble (+0.3 clearance): it moves along the
    # ring on its own side (left) and outwards, away from the centre
    b = make_bubble([(0, (3.7, 5.0)), (1, (6.7, 5.0))], P)
    p = (5.0, 3.0)
    wp = detour_waypoint(p, (5.0, 9.0), [b], P)
    assert wp is not None
    assert wp[0] < 5.0
    assert math.dist(wp, b.centre) > math.dist(p, b.centre)
    assert math.dist(wp, p) == pytest.approx(P.planner.detour_lookahead_m)


# ------------------------------------------------------------------ rollouts (Eqs. 4-7)
def _rollout_obs(x, y, theta, v, goal, peds=()):
    return Observation(
        step=0,
        t_s=0.0,
        wheelchair=WheelchairState(x, y, theta, v),
        pedestrians=tuple(
            PedestrianState(i, px, py, vx, vy) for i, (px, py, vx, vy) in enumerate(peds)
        ),
        goal=goal,
        room_width_m=10.0,
        room_height_m=10.0,
    )


def test_rollout_free_straight_line():
    from saatt_mj.nav.scorer import rollout_hypothesis

    # at v_nom = 1.5 facing a goal 10 m ahead: 30 steps x 0.15 m = 4.5 m -> progress 0.45
    obs = _rollout_obs(1.0, 5.0, 0.0, 1.5, (11.0, 5.0))
    s = rollout_hypothesis(obs, Hypothesis.make({}), [], [], P)
    assert s.n_coll == 0 and not s.bubble_violation
    assert s.s_progress == pytest.approx(0.45)
    assert s.s_safety == 1.0
    assert s.s_total == pytest.approx(10 * 0.45 + 20 * 1.0)


def test_rollout_through_a_detected_bubble():
    from saatt_mj.nav.scorer import rollout_hypothesis

    # a still pair at (3.5, 4.5) and (6.5, 4.5); the chair drives straight up x = 5 at 1.5 m/s
    # (clearance 1.5 - 0.7 = 0.8 > d_stop: no stop), y: 1 -> 5.5, progress 4.5 / 8 = 0.5625;
    # closest centre distance at y = 4.45: sqrt(1.5^2 + 0.05^2); it enters the 2.1 m bubble.
    peds = [(3.5, 4.5, 0.0, 0.0), (6.5, 4.5, 0.0, 0.0)]
    obs = _rollout_obs(5.0, 1.0, PI / 2, 1.5, (5.0, 9.0), peds)
    bubble = make_bubble([(0, (3.5, 4.5)), (1, (6.5, 4.5))], P)
    h = Hypothesis.make({0: "constant_velocity", 1: "constant_velocity"}, [[0, 1]])
    s = rollout_hypothesis(obs, h, [], [bubble], P)
    d_min = math.hypot(1.5, 0.05)
    assert s.n_coll == 0 and s.bubble_violation
    assert s.s_progress == pytest.approx(0.5625)
    assert s.s_safety == pytest.approx(d_min / 2.0)
    assert s.s_total == pytest.approx(10 * 0.5625 + 20 * d_min / 2.0 - 100)
    # the same rollout without the detected bubble has no violation penalty
    s2 = rollout_hypothesis(obs, h, [], [], P)
    assert not s2.bubble_violation
    assert s2.s_total == pytest.approx(s.s_total + 100)


def test_rollout_intent_scales_pedestrian_velocity():
    from saatt_mj.nav.scorer import rollout_hypothesis

    # a pedestrian 1 m behind the chair (ignored by the planner: not ahead) walking the same
    # way at 2 m/s. Constant velocity / rush (Eq. 4: 2 or 3 m/s) catch up with the chair at
    # 1.5 m/s: collisions. Yield (0.4 m/s) falls behind: no collision, the closest distance is
    # after the first step, 1.15 - 0.04 = 1.11 m, and the chair drives 30 x 0.15 = 4.5 m of 8.
    obs = _rollout_obs(1.0, 5.0, 0.0, 1.5, (9.0, 5.0), [(0.0, 5.0, 2.0, 0.0)])
    cv = rollout_hypothesis(obs, Hypothesis.make({0: "constant_velocity"}), [], [], P)
    ru = rollout_hypothesis(obs, Hypothesis.make({0: "rush"}), [], [], P)
    yi = rollout_hypothesis(obs, Hypothesis.make({0: "yield"}), [], [], P)
    assert yi.n_coll == 0
    assert yi.s_safety == pytest.approx(1.11 / 2.0)
    assert yi.s_progress == pytest.approx(4.5 / 8.0)
    assert yi.s_total == pytest.approx(10 * 4.5 / 8.0 + 20 * 1.11 / 2.0)
    for s in (cv, ru):
        assert s.n_coll > 0
        assert s.s_safety == pytest.approx(max(0.0, 1 - s.n_coll / 30 * 2))
        assert s.s_total == pytest.approx(10 * s.s_progress + 20 * s.s_safety - 50 * s.n_coll)
        assert s.s_total < yi.s_total
