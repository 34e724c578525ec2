"""Rollout-based hypothesis scorer, Eqs. 4-7 (``eq:ped_velocity`` .. ``eq:total``).

A rollout simulates the wheelchair's own closed loop (rule planner + pure pursuit on the
kinematic model shared with the 2D world) for ``horizon_steps`` against pedestrians
moving at the hypothesis's scaled velocities (Eq. 4). The room's walls hold the simulated
chair as the worlds do, and a step where its footprint touches a wall counts in n_coll
like a pedestrian collision (issue 13; the paper's rollouts have no walls).
"""

from __future__ import annotations

import math

from saatt_mj.nav.planner import Bubble, rule_plan
from saatt_mj.nav.pure_pursuit import pure_pursuit
from saatt_mj.params import Params, RolloutParams
from saatt_mj.types import Hypothesis, Observation, ScoredHypothesis
from saatt_mj.world2d.kinematics import clamp_to_room, unicycle_step


def scaled_velocity(
    vx: float, vy: float, intent: str, rollout: RolloutParams
) -> tuple[float, float]:
    """Eq. 4: alpha_yield v, alpha_rush v, or v."""
    scale = {"yield": rollout.alpha_yield, "rush": rollout.alpha_rush}.get(intent, 1.0)
    return vx * scale, vy * scale


def safety_score(n_coll: int, d_min_m: float, rollout: RolloutParams) -> float:
    """Eq. 5 (``eq:safety``)."""
    if n_coll > 0:
        return max(0.0, 1.0 - n_coll / rollout.horizon_steps * 2.0)
    if d_min_m < rollout.d_safe_m:
        return min(1.0, d_min_m / rollout.d_safe_m)
    return 1.0


def progress_score(d0_m: float, df_m: float) -> float:
    """Eq. 6 (``eq:progress``)."""
    if d0_m <= 1e-9:
        return 0.0
    return max(0.0, (d0_m - df_m) / d0_m)


def total_score(
    s_progress: float, s_safety: float, n_coll: int, bubble_violation: bool, rollout: RolloutParams
) -> float:
    """Eq. 7 (``eq:total``)."""
    return (
        rollout.w_p * s_progress
        + rollout.w_s * s_safety
        - rollout.lambda_c * n_coll
        - rollout.lambda_b * float(bubble_violation)
    )


def choose_hypothesis(
    scored: list[ScoredHypothesis], support: list[int], rollout: RolloutParams
) -> int:
    """Index of the hypothesis that drives the planner.

    The paper takes the highest S_total (Eq. 7). Beyond it, scores within
    ``rollout.tie_margin`` of the best are ties, and of them the one most of the k samples
    gave (``support``, per entry) wins; then the higher score, then the earlier entry. With
    equal support, or a margin of 0, this is the paper's argmax (its first maximum).
    """
    totals = [s.s_total for s in scored]
    best = max(totals)
    if rollout.tie_margin <= 0.0:
        return totals.index(best)
    near = [i for i, t in enumerate(totals) if t >= best - rollout.tie_margin]
    return max(near, key=lambda i: (support[i], totals[i], -i))


def rollout_hypothesis(
    obs: Observation,
    hypothesis: Hypothesis,
    own_bubbles: list[Bubble],
    detected_bubbles: list[Bubble],
    params: Params,
) -> ScoredHypothesis:
    """Simulate ``hypothesis`` for h steps and score it.

    The wheelchair plans with ``own_bubbles`` (the hypothesis's groups); a bubble
    violation (S_social < 0) is entering any of ``detected_bubbles`` (every group named
    by the current hypothesis set).
    """
    ro, env, pp = params.rollout, params.env, params.pursuit
    wc = obs.wheelchair
    x, y, theta, v = wc.x, wc.y, wc.theta, wc.v
    intents = dict(hypothesis.intents)
    peds = []
    for p in obs.pedestrians:
        vx, vy = scaled_velocity(p.vx, p.vy, intents.get(p.id, "constant_velocity"), ro)
        peds.append([p.id, p.x, p.y, p.radius_m, vx, vy])
    goal = obs.goal
    d0 = math.dist((x, y), goal)
    n_coll, d_min, violated = 0, math.inf, False
    dt = env.dt_s
    room = (obs.room_width_m, obs.room_height_m)
    for _ in range(ro.horizon_steps):
        plan = rule_plan(
            x,
            y,
            theta,
            goal,
            [(q[0], q[1], q[2], q[3], q[4], q[5]) for q in peds],
            intents,
            own_bubbles,
            True,
            params,
            room,
            pass_still=True,
            v=v,
        )
        cmd = pure_pursuit(x, y, theta, v, plan.waypoint, plan.v_ref, pp, plan.brake)
        x, y, theta, v, _ = unicycle_step(
            x, y, theta, v, cmd.a, cmd.omega, dt, env.v_max_mps, env.omega_max_radps
        )
        x, y, step_coll = clamp_to_room(x, y, env.r_wc_m, room[0], room[1])
        for q in peds:
            q[1] += q[4] * dt
            q[2] += q[5] * dt
            d = math.hypot(q[1] - x, q[2] - y)
            d_min = min(d_min, d)
            if d < env.r_wc_m + q[3]:
                step_coll = True
        n_coll += step_coll
        if not violated:
            for b in detected_bubbles:
                if math.dist((x, y), b.centre) < b.radius_m:
                    violated = True
                    break
        if math.dist((x, y), goal) < env.goal_tolerance_m:
            break
    s_safety = safety_score(n_coll, d_min, ro)
    s_progress = progress_score(d0, math.dist((x, y), goal))
    return ScoredHypothesis(
        hypothesis=hypothesis,
        s_safety=s_safety,
        s_progress=s_progress,
        n_coll=n_coll,
        bubble_violation=violated,
        s_total=total_score(s_progress, s_safety, n_coll, violated, ro),
    )
