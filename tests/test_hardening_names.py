"""Security: a scenario's name (or an episode name) can never make the suite write outside
the run directory (issue 11, item 1)."""

from __future__ import annotations

import numpy as np
import pytest

from saatt_mj.errors import ConfigError, RecordingError, ScenarioError
from saatt_mj.eval.cli import main as eval_main
from saatt_mj.eval.store import RunStore, episode_name
from saatt_mj.names import check_name
from saatt_mj.scenarios import load

SCENARIO = """
name = {name}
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

BAD_NAMES = [
    '"../../x"',
    '"/tmp/abs"',
    '"a/b"',
    '"a\\\\b"',
    '".hidden"',
    '"a\\nb"',
    '"a\\u0000b"',
    '"a b"',
    '"é"',
    '""',
    '"' + "a" * 65 + '"',
    "3",
]


@pytest.mark.parametrize("name", BAD_NAMES)
def test_bad_scenario_name_is_refused_naming_file_and_field(tmp_path, name):
    path = tmp_path / "bad.toml"
    path.write_text(SCENARIO.format(name=name))
    with pytest.raises(ScenarioError) as info:
        load(path)
    msg = str(info.value)
    assert str(path) in msg and "name:" in msg and "A-Z a-z 0-9" in msg
    assert "\n" not in msg


@pytest.mark.parametrize("name", ["A", "B_back", "D-crowd-2", "x" * 64, "7"])
def test_plain_names_load(tmp_path, name):
    path = tmp_path / "ok.toml"
    path.write_text(SCENARIO.format(name=f'"{name}"'))
    assert load(path).name == name


def test_scenario_name_argument_is_not_a_path():
    with pytest.raises(ScenarioError, match="unknown scenario"):
        load("../tasks/A")


def test_traversal_name_writes_nothing_outside_out(tmp_path):
    """The run is refused up front (exit 2) and no episode file lands anywhere."""
    (tmp_path / "deep" / "er").mkdir(parents=True)
    spec = tmp_path / "deep" / "er" / "evil.toml"
    spec.write_text(SCENARIO.format(name='"../../../evil"'))
    out = tmp_path / "deep" / "er" / "run"
    rc = eval_main(
        [
            "--backend",
            "2d",
            "--hypotheses",
            "heuristic",
            "--methods",
            "astar",
            "--seeds",
            "0",
            "--scenarios",
            str(spec),
            "--no-record",
            "--no-report",
            "--no-progress",
            "--workers",
            "0",
            "--out",
            str(out),
        ]
    )
    assert rc == 2
    written = [p for p in tmp_path.rglob("*") if p.suffix in (".npz", ".jsonl", ".rrd")]
    assert written == []


@pytest.mark.parametrize(
    "parts",
    [("../x", "saatt", 0), ("A", "../m", 0), ("A", "saatt", "0/../../y"), ("A", "saatt", -1)],
)
def test_episode_name_refuses_path_parts(parts):
    with pytest.raises(ConfigError):
        episode_name(*parts)


def test_store_refuses_a_name_that_escapes(tmp_path):
    store = RunStore(tmp_path / "run")
    store.prepare()
    arrays = {"t": np.zeros(2)}
    for name in ("../../escaped", "/tmp/escaped_abs", "a/../../escaped"):
        with pytest.raises(ConfigError):
            store.write_episode_files(name, arrays, [])
    assert not list(tmp_path.rglob("escaped*"))
    store.write_episode_files("A_astar_0", arrays, [])
    assert (tmp_path / "run" / "trajectories" / "A_astar_0.npz").is_file()


def test_store_refuses_a_symlinked_folder_that_leads_outside(tmp_path):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    run = tmp_path / "run"
    run.mkdir()
    (run / "trajectories").symlink_to(elsewhere, target_is_directory=True)
    store = RunStore(run)
    with pytest.raises(ConfigError, match="outside the run directory"):
        store.write_episode_files("A_astar_0", {"t": np.zeros(2)}, [])
    assert list(elsewhere.iterdir()) == []


@pytest.mark.parametrize("episode", ["../x", "/etc/passwd", "a\nb", ".x", "x" * 161])
def test_view_episode_name_is_checked(tmp_path, episode):
    from saatt_mj.recording.reader import resolve_episode

    rec = tmp_path / "recordings"
    rec.mkdir()
    (rec / "A_saatt_0.rrd").write_bytes(b"")
    with pytest.raises(RecordingError, match="--episode: must be"):
        resolve_episode(tmp_path, episode)


def test_suite_name_cannot_climb(tmp_path):
    from saatt_mj.eval.suite import load_suite

    for name in ("..", ".", "../up", ".hidden"):
        path = tmp_path / "s.toml"
        path.write_text(f'name = "{name}"\n')
        with pytest.raises(ConfigError, match="field 'name': must be"):
            load_suite(path)
    path.write_text('name = "paper.v2"\n')
    assert load_suite(path).name == "paper.v2"


def test_check_name_rule_is_strict():
    for ok in ("A", "a-b_c", "0"):
        assert check_name(ok) == ok
    for bad in ("", "-a", "_a", "a.b", "a\n", "a\x00", None, 5):
        with pytest.raises(ConfigError):
            check_name(bad)
