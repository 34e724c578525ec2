"""The 3D scene of a recording: room, goal, true bubbles, wheelchair and pedestrians,
trail, waypoints and the decisions' plan traces (``world/...``, metres, z up)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import rerun as rr

from saatt_mj.geometry import yaw_quats_xyzw
from saatt_mj.metrics import bubble_of_group
from saatt_mj.recording.entities import (
    C_DET_BUBBLE,
    C_DETOUR,
    C_FLOOR,
    C_FORCE,
    C_GOAL,
    C_INTENT,
    C_PATH,
    C_PED,
    C_TRAIL,
    C_TRUE_BUBBLE,
    C_WALL,
    C_WAYPOINT,
    C_WC,
    PED_HEIGHT_M,
    PEDESTRIANS,
    TRAIL_MAX_POINTS,
    WC_HEIGHT_M,
    WHEELCHAIR,
    pack,
    style,
    trail_indices,
)
from saatt_mj.recording.mujoco_scene import draw_geoms, tracked_body
from saatt_mj.recording.text import chosen_intents
from saatt_mj.types import ForceTrace, HypothesisPlanTrace, PathTrace

if TYPE_CHECKING:
    from saatt_mj.recording.writer import Writer


def static_scene(w: Writer) -> None:
    """Room (MJCF scenery on MuJoCo), goal and the true bubble(s), Eq. 9."""
    lay, env, planner = w.layout, w.params.env, w.params.planner
    W, H = float(lay.room_width_m), float(lay.room_height_m)
    w.static_cached(("vc",), "world", lambda: [rr.ViewCoordinates.RIGHT_HAND_Z_UP])
    floor = ([W / 2, H / 2, -0.01], [W / 2, H / 2, 0.01])
    if w.scene is not None and w.scene.static_geoms:
        draw_geoms(w, "world/room/mjcf", w.scene.static_geoms)
        w.static_cached(
            ("room-mjcf", W, H),
            "world/room",
            lambda: [
                rr.Boxes3D(
                    centers=[floor[0]],
                    half_sizes=[floor[1]],
                    colors=[C_FLOOR],
                    fill_mode="solid",
                ),
                rr.LineStrips3D(
                    [[[0, 0, 0.01], [W, 0, 0.01], [W, H, 0.01], [0, H, 0.01], [0, 0, 0.01]]],
                    colors=[C_WALL],
                ),
            ],
        )
    else:
        t, h = 0.1, 0.5
        w.static_cached(
            ("room", W, H),
            "world/room",
            lambda: [
                rr.Boxes3D(
                    centers=[
                        floor[0],
                        [W / 2, -t / 2, h / 2],
                        [W / 2, H + t / 2, h / 2],
                        [-t / 2, H / 2, h / 2],
                        [W + t / 2, H / 2, h / 2],
                    ],
                    half_sizes=[
                        floor[1],
                        [W / 2 + t, t / 2, h / 2],
                        [W / 2 + t, t / 2, h / 2],
                        [t / 2, H / 2, h / 2],
                        [t / 2, H / 2, h / 2],
                    ],
                    colors=[C_FLOOR] + [C_WALL] * 4,
                    fill_mode="solid",
                )
            ],
        )
    gx, gy = lay.goal
    w.static(
        "world/goal",
        rr.Cylinders3D(
            lengths=[0.02],
            radii=[env.goal_tolerance_m],
            centers=[[gx, gy, 0.01]],
            colors=[C_GOAL],
            fill_mode="solid",
            labels=["goal"],
        ),
    )
    # the scenario's true social bubble(s), Eq. 9
    ids = [p.id for p in lay.pedestrians]
    for gi, group in enumerate(lay.groups):
        cols = [ids.index(i) for i in group if i in ids]
        if not cols:
            continue
        pos = np.array([[[p.x, p.y] for p in o.pedestrians] for o in w.obs])[:, cols]  # (T, m, 2)
        label = f"true group {list(group)}"
        ent = f"world/true_bubble/g{gi}"
        style = dict(colors=[C_TRUE_BUBBLE], fill_mode="majorwireframe", labels=[label])
        if float(np.ptp(pos, axis=0).max()) <= 1e-6:  # members stand still: static
            c, r = bubble_of_group(pos[0], env.r_ped_m, planner.m_personal_m, planner.m_group_m)
            w.static(
                ent,
                rr.Cylinders3D(lengths=[0.05], radii=[r], centers=[[c[0], c[1], 0.025]], **style),
            )
        else:
            cr = [
                bubble_of_group(pos[k], env.r_ped_m, planner.m_personal_m, planner.m_group_m)
                for k in range(len(pos))
            ]
            cs = np.array([c for c, _ in cr])
            rs = np.array([r for _, r in cr])
            w.send(
                ent,
                rr.Cylinders3D.columns(radii=rs, centers=np.c_[cs, np.full(len(rs), 0.025)]),
            )
            w.static(ent, rr.Cylinders3D.from_fields(lengths=[0.05], **style))


def bodies(w: Writer) -> None:
    """The wheelchair and the pedestrians: the world's own shapes where it has them, else
    a cylinder and capsules posed from the observations (coloured by the chosen intent)."""
    env = w.params.env
    T = len(w.obs)
    mj_poses = w.scene.poses() if w.scene is not None else {}
    tracked = w.scene.bodies if w.scene is not None else {}
    wc = w.wc
    r = env.r_wc_m
    if WHEELCHAIR in tracked:
        tracked_body(w, tracked[WHEELCHAIR], mj_poses)
        w.static_cached(
            ("label",),
            f"{WHEELCHAIR}/label",
            lambda: [
                rr.Points3D(
                    [[0, 0, WC_HEIGHT_M + 0.3]],
                    radii=[0.01],
                    labels=["wheelchair"],
                    colors=[C_WC],
                )
            ],
        )
    else:
        w.send(
            WHEELCHAIR,
            rr.Transform3D.columns(
                translation=np.c_[wc[:, :2], np.zeros(T)], quaternion=yaw_quats_xyzw(wc[:, 2])
            ),
        )
        w.static_cached(
            ("wc", r),
            f"{WHEELCHAIR}/body",
            lambda: [
                rr.Cylinders3D(
                    lengths=[WC_HEIGHT_M],
                    radii=[r],
                    centers=[[0, 0, WC_HEIGHT_M / 2]],
                    colors=[C_WC],
                    fill_mode="solid",
                    labels=["wheelchair"],
                ),
                rr.Arrows3D(
                    vectors=[[1.5 * r, 0, 0]],
                    origins=[[0, 0, WC_HEIGHT_M + 0.02]],
                    colors=[(250, 250, 250, 255)],
                    radii=[0.05],
                ),
            ],
        )
    # pedestrians: (T, N, 5) = x, y, vx, vy, yaw, in the layout's id order
    ids = [p.id for p in w.layout.pedestrians] or [p.id for p in w.obs[0].pedestrians]
    col = {pid: j for j, pid in enumerate(ids)}
    P = np.full((T, len(ids), 5), np.nan)
    radius = np.full(len(ids), env.r_ped_m)
    for k, o in enumerate(w.obs):
        for p in o.pedestrians:
            j = col.get(p.id)
            if j is not None:
                P[k, j] = (p.x, p.y, p.vx, p.vy, p.yaw)
                radius[j] = p.radius_m
    present = ~np.isnan(P[:, :, 0]).any(axis=0)
    w.ped_xy, w.ped_radius = P[:, :, :2], radius  # reused for the clearance series
    colors = intent_colors(w, ids)  # (T, N)
    for j, pid in enumerate(ids):
        if not present[j]:
            continue
        ent = f"{PEDESTRIANS}/p{pid}"
        if ent in tracked:
            tracked_body(w, tracked[ent], mj_poses)
            w.static_cached(
                ("label",),
                f"{ent}/label",
                lambda pid=pid: [
                    rr.Points3D(
                        [[0, 0, PED_HEIGHT_M + 0.25]],
                        radii=[0.01],
                        labels=[f"p{pid}"],
                        colors=[C_PED],
                    )
                ],
            )
            continue
        yaw = P[:, j, 4]
        c, sn = np.cos(yaw), np.sin(yaw)
        vx, vy = P[:, j, 2], P[:, j, 3]
        v_local = np.c_[
            c * vx + sn * vy, -sn * vx + c * vy, np.zeros(T)
        ]  # velocity in the body frame
        w.send(
            ent,
            [
                *rr.Transform3D.columns(
                    translation=np.c_[P[:, j, :2], np.zeros(T)], quaternion=yaw_quats_xyzw(yaw)
                ),
                *rr.Arrows3D.columns(vectors=v_local, origins=np.tile([0.0, 0.0, 0.05], (T, 1))),
                *style(rr.Arrows3D, T, colors=C_PED, radii=0.03),
            ],
        )
        rj = float(radius[j])
        body = f"{ent}/body"
        # colour = SAATT's chosen intent for this pedestrian (orange otherwise)
        if w.decisions and (colors[:, j] != colors[0, j]).any():
            w.send(body, rr.Capsules3D.columns(colors=colors[:, j]))
            color_kw: dict[str, Any] = {}
        else:
            color_kw = {"colors": [int(colors[0, j])]}
        w.static_cached(
            ("ped", rj, tuple(color_kw.get("colors", ()))),
            body,
            lambda rj=rj, pid=pid, color_kw=color_kw: [
                rr.Capsules3D.from_fields(
                    lengths=[PED_HEIGHT_M - 2 * rj],
                    radii=[rj],
                    translations=[[0, 0, rj]],
                    fill_mode="solid",
                    labels=[f"p{pid}"],
                    **color_kw,
                ),
                rr.Arrows3D(
                    vectors=[[1.5 * rj, 0, 0]],
                    origins=[[0, 0, 1.2]],
                    colors=[(250, 250, 250, 255)],
                    radii=[0.03],
                ),
            ],
        )


def intent_colors(w: Writer, ped_ids: list[int]) -> np.ndarray:
    """(T, N) packed RGBA per observation and pedestrian: SAATT's chosen intent, else orange."""
    default = pack(C_PED)
    packed = {k: pack(v) for k, v in C_INTENT.items()}
    out = np.full((len(w.obs), len(ped_ids)), default, np.uint32)
    last: list[int] | None = None
    for k in range(len(w.obs)):
        if k < len(w.decisions):
            intents = chosen_intents(w.decisions[k])
            last = (
                [packed.get(intents.get(pid, ""), default) for pid in ped_ids]
                if intents is not None
                else None
            )
        if last is not None:
            out[k] = last
    return out


def trail_and_waypoint(w: Writer) -> None:
    """The path so far (a strip per step) and each decision's waypoint."""
    xy = w.wc[:, :2]
    T = len(xy)
    L = max(1, min(T, TRAIL_MAX_POINTS))
    idx = trail_indices(T, L)  # (T, L): strip k is the path up to step k, padded
    strips = np.dstack([xy[idx], np.full((T, L), 0.02)]).astype(np.float32)
    w.send(
        "world/trail",
        [
            *rr.LineStrips3D.columns(strips=strips),
            *style(rr.LineStrips3D, T, colors=C_TRAIL, radii=0.03),
        ],
    )
    if not w.decisions:
        return
    wp = np.array([d.waypoint for d in w.decisions], float)
    labels = [f"v_ref {d.v_ref:.2f} m/s" for d in w.decisions]
    w.send(
        "world/waypoint",
        [
            *rr.Points3D.columns(positions=np.c_[wp, np.full(len(wp), 0.05)], labels=labels),
            *style(rr.Points3D, len(wp), colors=C_WAYPOINT, radii=0.1),
        ],
        w.d_steps,
        w.d_times,
    )


def plan(w: Writer) -> None:
    """The decisions' plan traces: A* path, SFM force, SAATT's detour and bubbles."""
    ds = w.decisions
    if not ds:
        return
    st, tt = w.d_steps, w.d_times
    wc = w.wc[: len(ds), :2]
    plans = [d.plan for d in ds]
    if any(isinstance(p, PathTrace) for p in plans):
        strips, n = [], []
        for p in plans:
            path = p.path.reshape(-1, 2) if isinstance(p, PathTrace) else np.zeros((0, 2))
            ok = len(path) >= 2
            if ok:
                strips.append(np.c_[path, np.full(len(path), 0.03)])
            n.append(int(ok))
        w.send(
            "world/plan/path",
            [
                *rr.LineStrips3D.columns(strips=strips).partition(n),
                *style(rr.LineStrips3D, len(n), colors=C_PATH, radii=0.03, labels="A* path"),
            ],
            st,
            tt,
        )
    if any(isinstance(p, ForceTrace) for p in plans):
        vec, org, n = [], [], []
        for k, p in enumerate(plans):
            ok = isinstance(p, ForceTrace) and len(p.force) >= 2
            if ok:
                vec.append([float(p.force[0]), float(p.force[1]), 0.0])
                org.append([wc[k, 0], wc[k, 1], 1.1])
            n.append(int(ok))
        w.send(
            "world/plan/force",
            [
                *rr.Arrows3D.columns(
                    vectors=np.asarray(vec, float).reshape(-1, 3),
                    origins=np.asarray(org, float).reshape(-1, 3),
                ).partition(n),
                *style(rr.Arrows3D, len(n), colors=C_FORCE, radii=0.05, labels="SFM net force"),
            ],
            st,
            tt,
        )
    if not any(isinstance(p, HypothesisPlanTrace) for p in plans):
        return
    traces = [p if isinstance(p, HypothesisPlanTrace) else None for p in plans]
    pts, n = [], []
    for p in traces:
        ok = p is not None and p.detour is not None
        if ok:
            pts.append([float(p.detour[0]), float(p.detour[1]), 0.05])
        n.append(int(ok))
    w.send(
        "world/plan/detour",
        [
            *rr.Points3D.columns(positions=np.asarray(pts, float).reshape(-1, 3)).partition(n),
            *style(rr.Points3D, len(n), colors=C_DETOUR, radii=0.15, labels="detour"),
        ],
        st,
        tt,
    )
    cs, rs, labs, n = [], [], [], []
    for p in traces:
        bubbles = p.bubbles if p is not None else ()
        for b in bubbles:
            cs.append([float(b.centre[0]), float(b.centre[1]), 0.04])
            rs.append(float(b.radius_m))
            labs.append(f"detected bubble {list(b.members)}")
        n.append(len(bubbles))
    w.send(
        "world/plan/bubbles",
        [
            *rr.Cylinders3D.columns(
                centers=np.asarray(cs, float).reshape(-1, 3), radii=rs, labels=labs
            ).partition(n),
            *style(rr.Cylinders3D, len(n), lengths=0.08, colors=C_DET_BUBBLE),
        ],
        st,
        tt,
    )
    # (a per-row fill mode converts every row's enum in Python: static is cheaper)
    w.static_cached(
        ("wire",),
        "world/plan/bubbles",
        lambda: [rr.Cylinders3D.from_fields(fill_mode="majorwireframe")],
    )
