"""Scenario, suite and params files: each hostile value is refused with one line naming the
file, the field and the stated limit (issue 11, item 9; limits in docs/limits.md)."""

from __future__ import annotations

import pytest

from saatt_mj.errors import ConfigError, ScenarioError
from saatt_mj.eval.cli import main as eval_main
from saatt_mj.eval.suite import load_params_file, load_suite, parse_seeds, resolve
from saatt_mj.params import PARAM_LIMITS, Params, params_from_dict
from saatt_mj.scenarios import load

HEAD = """name = "T"
{top}
[room]
width_m = {w}
height_m = 10.0

[start]
x = 5.0
y = 1.0

[goal]
x = {gx}
y = 9.0
"""


def scenario(top: str = "", w: str = "10.0", gx: str = "5.0", peds: str = "") -> str:
    return HEAD.format(top=top, w=w, gx=gx) + peds


def ped(body: str) -> str:
    return "\n[[pedestrians]]\n" + body + "\n"


def refused(tmp_path, text: str | bytes) -> str:
    path = tmp_path / "s.toml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(ScenarioError) as info:
        load(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: ") and "\n" not in msg
    return msg


@pytest.mark.parametrize(
    "text, field, limit",
    [
        (scenario(top='min_start_goal_m = "far"'), "min_start_goal_m", "expected a number"),
        (scenario(top="min_start_goal_m = nan"), "min_start_goal_m", "finite"),
        (scenario(w="true"), "room.width_m", "expected a number"),
        (scenario(w="500.0"), "room.width_m", "[1, 50]"),
        (scenario(w="1e400"), "room.width_m", "finite"),
        (scenario(gx="-1.0"), "goal.x", "outside the room"),
        (scenario(gx='["a", "b"]'), "goal.x", "expected a number"),
        (scenario(peds=ped('kind = ["a"]')), "pedestrians[0].kind", "valid"),
        (scenario(peds=ped("kind = {a = 1}")), "pedestrians[0].kind", "valid"),
        (
            scenario(peds=ped('kind = "path"\nwaypoints = [["a", "b"]]\nspeed_mps = 1.0')),
            "pedestrians[0].waypoints[0].x",
            "expected a number",
        ),
        (
            scenario(peds=ped('kind = "path"\nwaypoints = [[1.0, 2.0]]\nspeed_mps = true')),
            "pedestrians[0].speed_mps",
            "expected a number",
        ),
        (
            scenario(peds=ped('kind = "walkers"\ncount = 2.5')),
            "pedestrians[0].count",
            "expected an integer",
        ),
        (
            scenario(peds=ped('kind = "walkers"\ncount = 200')),
            "pedestrians[0].count",
            "[0, 50]",
        ),
        (
            scenario(peds=ped('kind = "standing"\nx = 2.0\ny = 4.0\nradius_m = -0.3')),
            "pedestrians[0].radius_m",
            "[0.05, 1]",
        ),
        (
            scenario(peds=ped('kind = "crossing"\nspeed_mps = 5.0')),
            "pedestrians[0].speed_mps",
            "[0, 3]",
        ),
        (
            scenario(peds=ped('kind = "walkers"\nbehaviour = [["yield"]]')),
            "pedestrians[0].behaviour",
            "valid",
        ),
        (
            scenario(peds=ped('kind = "crossing"\nspeed_mps = 1.0\nside = ["left"]')),
            "pedestrians[0].side",
            "left, right or random",
        ),
        (
            scenario(peds="".join(ped('kind = "walkers"\ncount = 20') for _ in range(3))),
            "pedestrians",
            "limit of 50",
        ),
    ],
)
def test_scenario_field_refused_with_its_limit(tmp_path, text, field, limit):
    msg = refused(tmp_path, text)
    assert f"{field}:" in msg and limit in msg, msg


@pytest.mark.parametrize(
    "data, reason",
    [
        (b"\xef\xbb\xbf" + scenario().encode(), "byte-order mark"),
        (scenario().replace("T", "T\xe9").encode("latin-1"), "not UTF-8"),
        (scenario().encode("utf-16"), "UTF-16"),
        (b"\x00\x01\x02\xff" * 50, "not UTF-8"),
        (b"x" * (2 << 20), "limit of 1048576"),
    ],
)
def test_unreadable_bytes_name_the_file(tmp_path, data, reason):
    assert reason in refused(tmp_path, data)


def test_goal_unreachable_for_the_footprint(tmp_path):
    # a row of standing people across the room at y = 5 (0.6 m apart: no 0.8 m gap)
    wall = "".join(ped(f'kind = "standing"\nx = {0.3 + 0.62 * i:.2f}\ny = 5.0') for i in range(16))
    msg = refused(tmp_path, scenario(peds=wall))
    assert "goal:" in msg and "cannot be reached" in msg and "radius 0.4 m" in msg
    # with two neighbours removed the chair (0.8 m wide) fits through the 1.26 m gap
    path = tmp_path / "ok.toml"
    gap = "".join(
        ped(f'kind = "standing"\nx = {0.3 + 0.62 * i:.2f}\ny = 5.0')
        for i in range(16)
        if i not in (8, 9)
    )
    path.write_text(scenario(peds=gap))
    assert len(load(path).sample(0).pedestrians) == 14


def test_goal_within_tolerance_of_the_start(tmp_path):
    text = HEAD.format(top="", w="10.0", gx="5.0").replace("y = 9.0", "y = 1.3")
    assert "0.5 m goal tolerance" in refused(tmp_path, text)


# ---------------------------------------------------------------------- params files
@pytest.mark.parametrize(
    "body, field, limit",
    [
        ("[env]\ndt_s = 0.0", "env.dt_s", "(0, 1]"),
        ("[env]\ndt_s = -0.1", "env.dt_s", "(0, 1]"),
        ("[env]\ndt_s = nan", "env.dt_s", "finite"),
        ("[env]\nmax_steps = 0", "env.max_steps", "[1, 100000]"),
        ("[env]\nmax_steps = 2.5", "env.max_steps", "an integer"),
        ("[env]\nmax_steps = true", "env.max_steps", "an integer"),
        ("[env]\ndt_s = true", "env.dt_s", "a number"),
        ("[env]\ngoal_tolerance_m = 50.0", "env.goal_tolerance_m", "(0, 5]"),
        ("[env]\nr_wc_m = -0.4", "env.r_wc_m", "[0.1, 1]"),
        ("[env]\narticulated_pedestrians = 1", "env.articulated_pedestrians", "true or false"),
        ("[astar]\nresolution_m = 0.01", "astar.resolution_m", "(0.01, 1]"),
        ("[astar]\nresolution_m = 1.5", "astar.resolution_m", "(0.01, 1]"),
        ("[trigger]\nk = 0", "trigger.k", "[1, 64]"),
        ("[rollout]\nhorizon_steps = 1000000000", "rollout.horizon_steps", "[1, 1000]"),
        ("[planner.yield_thresholds]\nv_slow_mps = 9.0", "yield_thresholds.v_slow_mps", "[0, 3]"),
        ("[env]\nv_max_mps = 1e400", "env.v_max_mps", "finite"),
    ],
)
def test_params_file_refused_with_its_limit(tmp_path, body, field, limit):
    path = tmp_path / "p.toml"
    path.write_text(body + "\n")
    with pytest.raises(ConfigError) as info:
        load_params_file(path)
    msg = str(info.value)
    assert str(path) in msg and field in msg and limit in msg and "\n" not in msg, msg


def test_default_params_lie_inside_their_limits():
    p = Params()
    for name, (lo, hi, lo_open) in PARAM_LIMITS.items():
        value = p
        for part in name.split("."):
            value = getattr(value, part)
        assert (value > lo if lo_open else value >= lo) and value <= hi, name
    assert params_from_dict({"env": {"max_steps": 3, "dt_s": 0.05}}).env.max_steps == 3


def test_goal_tolerance_larger_than_the_start_goal_distance(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text("[env]\ngoal_tolerance_m = 4.5\n")
    spec = tmp_path / "near.toml"
    spec.write_text(HEAD.format(top="", w="10.0", gx="5.0").replace("y = 9.0", "y = 4.0"))
    suite = tmp_path / "s.toml"
    suite.write_text('name = "s"\nbackend = "2d"\nhypotheses = "heuristic"\n')
    with pytest.raises(ConfigError, match=r"goal_tolerance_m = 4.5 m is not below"):
        resolve(load_suite(suite), scenarios=str(spec), params_file=str(path))


def test_astar_grid_cap(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text("[astar]\nresolution_m = 0.015\n")
    spec = tmp_path / "big.toml"
    spec.write_text(scenario(w="40.0"))
    suite = tmp_path / "s.toml"
    suite.write_text('name = "s"\nbackend = "2d"\nhypotheses = "heuristic"\n')
    with pytest.raises(ConfigError, match=r"1000000 A\* cells|more than the limit of 1000000"):
        resolve(load_suite(suite), scenarios=str(spec), params_file=str(path))


# ---------------------------------------------------------------------- suite files
@pytest.mark.parametrize(
    "body, field",
    [
        ('name = "s"\nseeds = "0-99999999999"', "seeds"),
        ('name = "s"\nseeds = 100000000000000000000000000000', "seeds"),
        ('name = "s"\nrecord = 1', "record"),
        ('name = "s"\nbackend = ["2d"]', "backend"),
        ('name = "s"\n[params.env]\ndt_s = -1.0', "env.dt_s"),
    ],
)
def test_suite_file_refused(tmp_path, body, field):
    path = tmp_path / "suite.toml"
    path.write_text(body + "\n")
    with pytest.raises(ConfigError) as info:
        load_suite(path)
    msg = str(info.value)
    assert str(path) in msg and field in msg and "\n" not in msg, msg


def test_seed_limits():
    assert parse_seeds("0-9") == tuple(range(10))
    assert parse_seeds(4294967295) == (4294967295,)
    for bad in ("0-4294967296", "0-10000", [0, 2**40], "9" * 5000):
        with pytest.raises(ConfigError, match="out of bounds|at most"):
            parse_seeds(bad)


def test_cli_exit_2_one_line(tmp_path, capsys):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + scenario().encode())
    rc = eval_main(["--scenarios", str(path), "--backend", "2d", "--hypotheses", "heuristic"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and str(path) in err[0] and "byte-order mark" in err[0]
