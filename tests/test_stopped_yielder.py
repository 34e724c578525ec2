"""Passing a yielder who has stopped for the chair (``planner.pass_stopped_yielders``).

Scenes are generated here (a person standing at random offsets from the chair's way),
never the files in tasks/.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from saatt_mj.nav.planner import SQUEEZE_SIDE_DEG, rule_plan
from saatt_mj.nav.pure_pursuit import pure_pursuit
from saatt_mj.params import Params
from saatt_mj.world2d.kinematics import clamp_to_room, unicycle_step

P = Params()
ENV, PL = P.env, P.planner
PAPER = replace(P, planner=replace(PL, pass_stopped_yielders=False))
ROOM = (8.0, 12.0)


def _drive(person, intent, params, steps=300):
    """The chair from (4, 1) to (4, 11) past a person standing at ``person``, read as
    ``intent`` (SAATT's planner, kinematic model). Returns whether it arrived, the
    smallest clearance between its footprint and the person's body (m) and the highest
    v_ref (m/s) asked while they were ahead within the yield set's d_slow of them."""
    x, y, theta, v = 4.0, 1.0, math.pi / 2, 0.0
    goal = (4.0, 11.0)
    near, fast = math.inf, 0.0
    peds = [(0, person[0], person[1], ENV.r_ped_m, 0.0, 0.0)]
    for _ in range(steps):
        if math.dist((x, y), goal) < ENV.goal_tolerance_m:
            return True, near, fast
        plan = rule_plan(x, y, theta, goal, peds, {0: intent}, [], True, params, ROOM, True)
        clearance = math.dist((x, y), person) - ENV.r_wc_m - ENV.r_ped_m
        dx, dy = person[0] - x, person[1] - y
        bearing = (dx * math.cos(theta) + dy * math.sin(theta)) / math.hypot(dx, dy)
        # ahead: within SQUEEZE_SIDE_DEG of the heading (beyond it a still person of a
        # bubble is beside the chair, as for any bystander it passes)
        if bearing > math.cos(math.radians(SQUEEZE_SIDE_DEG)) and (
            clearance < PL.yield_thresholds.d_slow_m
        ):
            fast = max(fast, plan.v_ref)
        cmd = pure_pursuit(x, y, theta, v, plan.waypoint, plan.v_ref, params.pursuit, plan.brake)
        x, y, theta, v, _ = unicycle_step(
            x, y, theta, v, cmd.a, cmd.omega, ENV.dt_s, ENV.v_max_mps, ENV.omega_max_radps
        )
        x, y, _ = clamp_to_room(x, y, ENV.r_wc_m, *ROOM)
        near = min(near, math.dist((x, y), person) - ENV.r_wc_m - ENV.r_ped_m)
    return False, near, fast


def test_a_stopped_yielder_is_passed_slowly_not_waited_for():
    """A yielder standing in or beside the way: the paper's yield thresholds stop the chair
    short of them for good (they wait for it, it waits for them); passing them, the
    chair arrives, keeps its footprint clear of their body and drives no faster than the
    yield set's v_slow near them."""
    rng = np.random.default_rng(21)
    for _ in range(6):
        person = (4.0 + rng.uniform(-0.4, 0.4), rng.uniform(5.0, 7.0))
        arrived, near, fast = _drive(person, "yield", P)
        assert arrived, person
        assert near > 0.1, person
        assert fast <= PL.yield_thresholds.v_slow_mps, person
        arrived_paper, _, _ = _drive(person, "yield", PAPER)
        assert not arrived_paper, person


def test_a_walking_yielder_keeps_the_yield_thresholds():
    """Only a still yielder is passed: one walking (they may yet cross) keeps Eq. 8's
    yield set, the same decision with the rule on or off."""
    peds = [(0, 4.2, 3.0, ENV.r_ped_m, -0.6, 0.0)]
    on = rule_plan(4.0, 1.5, math.pi / 2, (4.0, 11.0), peds, {0: "yield"}, [], True, P, ROOM, True)
    off = rule_plan(
        4.0, 1.5, math.pi / 2, (4.0, 11.0), peds, {0: "yield"}, [], True, PAPER, ROOM, True
    )
    assert on == off
    assert on.v_ref == 0.0  # 0.8 m of clearance: within the yield set's 1 m stop
