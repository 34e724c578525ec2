"""Scenario specs: validation errors name the field; shipped A/B/C match their descriptions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from saatt_mj.errors import ConfigError, SaattError, ScenarioError
from saatt_mj.scenarios import available, load

SEEDS = range(30)

BASE_HEAD = """
name = "T"
description = "test"

[room]
width_m = 10.0
height_m = 10.0

[start]
x = 5.0
y = 1.0

[goal]
x = 5.0
y = 9.0
"""


def _write(tmp_path, text, name="spec.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _error(tmp_path, text) -> str:
    with pytest.raises(ScenarioError) as info:
        load(_write(tmp_path, text))
    return str(info.value)


def _ped(body: str) -> str:
    return BASE_HEAD + "\n[[pedestrians]]\n" + body


# -------------------------------------------------------------------------- valid
def test_valid_spec_samples_as_written(tmp_path):
    spec = load(
        _write(
            tmp_path,
            _ped('kind = "standing"\nx = 2.0\ny = 4.0\nfacing_deg = 90\n')
            + '\n[[pedestrians]]\nkind = "path"\nwaypoints = [[8.0, 2.0], [8.0, 8.0]]\n'
            + "speed_mps = 0.5\n",
        )
    )
    layout = spec.sample(3)
    assert layout.start == pytest.approx((5.0, 1.0, math.pi / 2))  # theta toward the goal
    assert layout.goal == (5.0, 9.0)
    standing, walker = layout.pedestrians
    assert (standing.id, walker.id) == (0, 1)
    assert standing.waypoints == ((2.0, 4.0),) and standing.facing_rad == pytest.approx(math.pi / 2)
    assert walker.waypoints == ((8.0, 2.0), (8.0, 8.0)) and walker.speed_mps == 0.5
    assert layout.groups == ()


def test_relative_placement(tmp_path):
    # along 0.25 of (5,1)->(5,9) is (5, 3); offset +1 m is to the left of the way: x = 4
    spec = load(_write(tmp_path, _ped('kind = "standing"\nalong = 0.25\noffset_m = 1.0\n')))
    (p,) = spec.sample(0).pedestrians
    assert p.waypoints[0] == pytest.approx((4.0, 3.0))
    spec = load(_write(tmp_path, _ped('kind = "conversing_pair"\nalong = 0.5\nspacing_m = 3.0\n')))
    layout = spec.sample(0)
    a, b = layout.pedestrians
    assert layout.groups == ((0, 1),)
    assert {a.waypoints[0], b.waypoints[0]} == {(3.5, 5.0), (6.5, 5.0)}


def test_error_hierarchy():
    assert issubclass(ScenarioError, ConfigError) and issubclass(ConfigError, SaattError)


def test_unknown_scenario_name():
    with pytest.raises(ScenarioError) as info:
        load("no_such_scenario")
    assert "no_such_scenario" in str(info.value) and "A" in str(info.value)


def test_not_toml(tmp_path):
    msg = _error(tmp_path, "name = \n")
    assert "TOML" in msg


# -------------------------------------------------------------------- unknown keys
def test_unknown_key_after_last_table(tmp_path):
    # TOML puts a key written after [goal] into the goal table
    msg = _error(tmp_path, BASE_HEAD + 'colour = "red"\n')
    assert "goal" in msg and "colour" in msg


def test_unknown_top_level_key_first(tmp_path):
    msg = _error(tmp_path, 'colour = "red"\n' + BASE_HEAD)
    assert "colour" in msg and "unknown" in msg


def test_unknown_key_in_table(tmp_path):
    msg = _error(tmp_path, BASE_HEAD.replace("[start]\n", "[start]\nz = 1.0\n"))
    assert "start" in msg and "'z'" in msg
    msg = _error(tmp_path, BASE_HEAD.replace("[room]\n", "[room]\ndepth_m = 3.0\n"))
    assert "room" in msg and "depth_m" in msg


def test_unknown_key_in_pedestrian(tmp_path):
    # a standing person has no speed
    msg = _error(tmp_path, _ped('kind = "standing"\nx = 2.0\ny = 4.0\nspeed_mps = 1.0\n'))
    assert "pedestrians[0]" in msg and "speed_mps" in msg


# ----------------------------------------------------------------- outside the room
@pytest.mark.parametrize(
    "old, new, field",
    [
        ("x = 5.0\ny = 1.0", "x = [1.0, 11.0]\ny = 1.0", "start.x"),
        ("x = 5.0\ny = 1.0", "x = 5.0\ny = -0.5", "start.y"),
        ("x = 5.0\ny = 9.0", "x = 5.0\ny = 12.0", "goal.y"),
    ],
)
def test_start_goal_outside_room(tmp_path, old, new, field):
    msg = _error(tmp_path, BASE_HEAD.replace(old, new))
    assert field in msg and "outside" in msg


def test_pedestrian_outside_room(tmp_path):
    msg = _error(tmp_path, _ped('kind = "standing"\nx = 10.5\ny = 4.0\n'))
    assert "pedestrians[0].x" in msg
    # inside [0, 10] but the body (radius 0.3) crosses the wall
    msg = _error(tmp_path, _ped('kind = "standing"\nx = 9.9\ny = 4.0\n'))
    assert "pedestrians" in msg and "outside" in msg
    msg = _error(
        tmp_path, _ped('kind = "path"\nwaypoints = [[1.0, 1.0], [12.0, 1.0]]\nspeed_mps = 1.0\n')
    )
    assert "pedestrians[0].waypoints[1].x" in msg and "outside" in msg


def test_start_body_against_wall(tmp_path):
    # start.x = 0.2 is inside [0, 10] but the 0.4 m chair is not
    msg = _error(tmp_path, BASE_HEAD.replace("x = 5.0\ny = 1.0", "x = 0.2\ny = 1.0"))
    assert "start" in msg and "outside" in msg


# ------------------------------------------------------------------ overlapping bodies
def test_overlapping_pedestrians(tmp_path):
    text = (
        _ped('kind = "standing"\nx = 3.0\ny = 5.0\n')
        + '\n[[pedestrians]]\nkind = "standing"\nx = 3.4\ny = 5.0\n'
    )
    msg = _error(tmp_path, text)
    assert "overlap" in msg and "pedestrian" in msg and "id 0" in msg and "id 1" in msg


def test_pedestrian_on_the_start(tmp_path):
    # 0.5 m from the start: less than 0.4 + 0.3
    msg = _error(tmp_path, _ped('kind = "standing"\nx = 5.0\ny = 1.5\n'))
    assert "overlap" in msg and "start" in msg


def test_pair_spacing_too_small(tmp_path):
    # two bodies of radius 0.3 cannot stand 0.4 m apart
    msg = _error(tmp_path, _ped('kind = "conversing_pair"\nalong = 0.5\nspacing_m = 0.4\n'))
    assert "pedestrians[0].spacing_m" in msg


# ---------------------------------------------------------------------- bad ranges
@pytest.mark.parametrize(
    "text, field",
    [
        (BASE_HEAD.replace("x = 5.0\ny = 1.0", "x = [6.0, 2.0]\ny = 1.0"), "start.x"),
        (
            _ped('kind = "crossing"\nalong = 0.5\nspeed_mps = [0.8, 0.4]\n'),
            "pedestrians[0].speed_mps",
        ),
        (
            _ped('kind = "conversing_pair"\nalong = 0.5\nspacing_m = [3.2, 2.8]\n'),
            "pedestrians[0].spacing_m",
        ),
        (_ped('kind = "standing"\nalong = [0.6, 0.4]\n'), "pedestrians[0].along"),
    ],
)
def test_range_low_above_high(tmp_path, text, field):
    msg = _error(tmp_path, text)
    assert field in msg and "above" in msg


@pytest.mark.parametrize(
    "text, field",
    [
        (BASE_HEAD.replace("x = 5.0\ny = 1.0", 'x = "left"\ny = 1.0'), "start.x"),
        (BASE_HEAD.replace("x = 5.0\ny = 1.0", "x = [1.0, 2.0, 3.0]\ny = 1.0"), "start.x"),
        (_ped('kind = "standing"\nalong = 1.5\n'), "pedestrians[0].along"),
        (_ped('kind = "crossing"\nalong = 0.5\nspeed_mps = -0.5\n'), "pedestrians[0].speed_mps"),
        (
            _ped('kind = "crossing"\nalong = 0.5\nspeed_mps = 0.5\nside = "up"\n'),
            "pedestrians[0].side",
        ),
        (BASE_HEAD.replace("width_m = 10.0", "width_m = [8.0, 10.0]"), "room"),
    ],
)
def test_bad_values(tmp_path, text, field):
    assert field in _error(tmp_path, text)


# ----------------------------------------------------------------- kinds and fields
def test_unknown_pedestrian_kind(tmp_path):
    msg = _error(tmp_path, _ped('kind = "dancing"\nx = 2.0\ny = 2.0\n'))
    assert "pedestrians[0].kind" in msg and "dancing" in msg and "standing" in msg


def test_unknown_behaviour(tmp_path):
    msg = _error(tmp_path, _ped('kind = "standing"\nx = 2.0\ny = 4.0\nbehaviour = "sprint"\n'))
    assert "pedestrians[0].behaviour" in msg and "sprint" in msg


@pytest.mark.parametrize(
    "text, field",
    [
        (BASE_HEAD.replace("[goal]\nx = 5.0\ny = 9.0\n", ""), "goal"),
        (BASE_HEAD.replace('name = "T"\n', ""), "name"),
        (BASE_HEAD.replace("[start]\nx = 5.0\ny = 1.0", "[start]\nx = 5.0"), "start.y"),
        (_ped('kind = "crossing"\nalong = 0.5\n'), "pedestrians[0].speed_mps"),
        (_ped('kind = "conversing_pair"\nalong = 0.5\n'), "pedestrians[0].spacing_m"),
        (_ped('kind = "path"\nspeed_mps = 0.5\n'), "pedestrians[0].waypoints"),
        (_ped("x = 2.0\ny = 2.0\n"), "pedestrians[0].kind"),
    ],
)
def test_missing_field(tmp_path, text, field):
    msg = _error(tmp_path, text)
    assert field in msg and "missing" in msg


def test_second_pedestrian_is_named(tmp_path):
    text = (
        _ped('kind = "standing"\nx = 2.0\ny = 4.0\n')
        + '\n[[pedestrians]]\nkind = "crossing"\nalong = 0.5\n'
    )
    assert "pedestrians[1].speed_mps" in _error(tmp_path, text)


# ------------------------------------------------------------- shipped scenarios
def test_shipped_scenarios_available():
    assert {"A", "B", "C"} <= set(available())


def _frame(layout):
    s, g = np.asarray(layout.start[:2]), np.asarray(layout.goal)
    length = float(np.linalg.norm(g - s))
    u = (g - s) / length
    return s, g, u, length


def _cross(u, w):
    return float(u[0] * w[1] - u[1] * w[0])


def _inside_room(p, r, layout):
    return r <= p[0] <= layout.room_width_m - r and r <= p[1] <= layout.room_height_m - r


def test_A_open_corridor():
    spec = load("A")
    for seed in SEEDS:
        layout = spec.sample(seed)
        s, g, u, length = _frame(layout)
        assert layout.pedestrians == () and layout.groups == ()
        assert (layout.room_width_m, layout.room_height_m) == (10.0, 10.0)
        assert 1.0 <= s[0] <= 9.0 and 1.0 <= s[1] <= 2.0
        assert 1.0 <= g[0] <= 9.0 and 8.0 <= g[1] <= 9.0
        assert length >= 6.0
        assert layout.start[2] == pytest.approx(math.atan2(u[1], u[0]))  # facing the goal


def test_B_conversing_pair_straddles_the_way():
    spec = load("B")
    for seed in SEEDS:
        layout = spec.sample(seed)
        s, g, u, length = _frame(layout)
        assert len(layout.pedestrians) == 2
        assert layout.groups == ((0, 1),)
        a, b = layout.pedestrians
        pa, pb = np.asarray(a.waypoints[0]), np.asarray(b.waypoints[0])
        for p in (a, b):  # both standing still
            assert len(p.waypoints) == 1 and p.speed_mps == 0.0
            assert _inside_room(p.waypoints[0], p.radius_m, layout)
        # face to face
        assert a.facing_rad == pytest.approx(math.atan2(*(pb - pa)[::-1]))
        assert b.facing_rad == pytest.approx(math.atan2(*(pa - pb)[::-1]))
        # the gap between their bodies lets the 0.8 m wheelchair through
        gap = float(np.linalg.norm(pa - pb)) - a.radius_m - b.radius_m
        assert gap > 0.8
        # one on each side of the start-goal line, between start and goal
        assert _cross(u, pa - s) * _cross(u, pb - s) < 0
        mid = (pa + pb) / 2
        along = float(np.dot(mid - s, u))
        assert 0.2 * length < along < 0.8 * length
        # the straight line crosses their gap: where it crosses the member axis lies between them
        axis = pb - pa
        denom = _cross(u, axis)
        lam = _cross(u, s - pa) / denom  # pa + lam * axis lies on the line
        assert 0.0 < lam < 1.0
        # start and goal lie outside the bubble (Eq. 9 with 0.3 + 0.15 + 0.15), so the
        # straight line enters it and a detour is needed
        r_bubble = 0.5 * float(np.linalg.norm(pa - pb)) + 0.3 + 0.15 + 0.15
        assert np.linalg.norm(s - mid) > r_bubble + 0.4
        assert np.linalg.norm(g - mid) > r_bubble + 0.5
        lateral = abs(_cross(u, mid - s))
        assert lateral < r_bubble - 0.4  # the straight path runs well inside the bubble


def test_C_crossing_pedestrian_meets_the_unreacting_wheelchair():
    spec = load("C")
    ts = np.arange(0.0, 15.0, 0.02)
    for seed in SEEDS:
        layout = spec.sample(seed)
        s, g, u, length = _frame(layout)
        (p,) = layout.pedestrians
        assert layout.groups == ()
        assert 0.4 <= p.speed_mps <= 0.8
        assert p.start_delay_s >= -1e-9
        assert len(p.waypoints) == 2
        (x0, y0), (x1, y1) = p.waypoints
        assert y0 == y1  # walks horizontally
        for wp in p.waypoints:
            assert _inside_room(wp, p.radius_m, layout)
        # it crosses the start-goal line
        assert _cross(u, np.array([x0, y0]) - s) * _cross(u, np.array([x1, y1]) - s) < 0
        # unreacted paths: the wheelchair at nominal 1.5 m/s straight to the goal
        best = math.inf
        for t in ts:
            wc = s + u * min(1.5 * t, length)
            best = min(best, float(np.linalg.norm(p.state_at(float(t))[0] - wc)))
        assert best < 1.0, f"seed {seed}: closest approach {best:.2f} m"
        # and a wheelchair accelerating from rest at 1 m/s^2 to 1.5 m/s would collide
        best_acc = math.inf
        for t in ts:
            travelled = 0.5 * t * t if t < 1.5 else 1.125 + 1.5 * (t - 1.5)
            wc = s + u * min(travelled, length)
            best_acc = min(best_acc, float(np.linalg.norm(p.state_at(float(t))[0] - wc)))
        assert best_acc < 0.7, f"seed {seed}: closest approach {best_acc:.2f} m"


# ------------------------------------------------------------------- determinism
@pytest.mark.parametrize("name", ["A", "B", "C"])
def test_same_seed_same_layout(name):
    spec1, spec2 = load(name), load(name)
    for seed in (0, 7, 29):
        assert spec1.sample(seed) == spec2.sample(seed)
        assert spec1.sample(seed) == spec1.sample(seed)


@pytest.mark.parametrize("name", ["A", "B", "C"])
def test_different_seeds_different_layouts(name):
    spec = load(name)
    layouts = [spec.sample(seed) for seed in SEEDS]
    starts = {lay.start for lay in layouts}
    assert len(starts) == len(layouts)
    assert len({lay.goal for lay in layouts}) == len(layouts)


# ------------------------------------------------------- walkers before fixed bodies
WALKERS_FIRST = """
[[pedestrians]]
kind = "walkers"
count = 12
speed_mps = [0.6, 1.2]
min_walk_m = 3.0
behaviour = ["constant_velocity", "yield"]

[[pedestrians]]
kind = "conversing_group"
size = 4
x = [4.0, 6.0]
y = [4.0, 6.0]
circle_radius_m = [0.8, 1.2]

[[pedestrians]]
kind = "standing"
x = [1.0, 2.0]
y = [6.0, 8.0]
"""


def test_walkers_declared_first_are_moved_clear_of_later_bodies(tmp_path):
    """Walkers may come before the fixed pedestrians of a file: a walker a later body
    overlaps is drawn again, clear of every body, keeping its speed and behaviour; the
    same seed gives the same layout; the walkers the file puts last are as they were."""
    first = load(_write(tmp_path, BASE_HEAD + WALKERS_FIRST, "first.toml"))
    moved = 0
    for seed in range(60):
        lay = first.sample(seed)
        assert lay == first.sample(seed)
        starts = [(np.asarray(p.waypoints[0]), p.radius_m) for p in lay.pedestrians]
        for i, (a, ra) in enumerate(starts):
            for b, rb in starts[i + 1 :]:
                assert np.linalg.norm(a - b) >= ra + rb
        walkers = lay.pedestrians[:12]
        assert all(len(w.waypoints) == 41 for w in walkers)
        assert all(np.linalg.norm(np.subtract(*w.waypoints[:2])) >= 3.0 for w in walkers)
        # the stream of the first draw is untouched: a moved walker's speed and
        # behaviour, and every later body, are what the first draw gave
        assert lay.pedestrians[12:] == _without_redraw(first, seed).pedestrians[12:]
        base = _without_redraw(first, seed)
        for w, b in zip(walkers, base.pedestrians[:12], strict=True):
            assert (w.speed_mps, w.behaviour) == (b.speed_mps, b.behaviour)
            moved += w.waypoints != b.waypoints
    assert moved > 0  # the file does overlap its walkers in some seeds


def _without_redraw(spec, seed):
    """The layout of ``seed`` as drawn before any walker is moved (no layout check)."""
    from unittest import mock

    with (
        mock.patch.object(type(spec), "_clear_walkers", lambda *a, **k: None),
        mock.patch.object(type(spec), "_check_layout", lambda *a, **k: None),
    ):
        return spec.sample(seed)
