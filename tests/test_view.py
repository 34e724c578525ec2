"""``python -m saatt_mj.view``: episode listing, resolution, commands, errors (no GUI)."""

from __future__ import annotations

import shlex
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from saatt_mj import scenarios
from saatt_mj.episode import run_episode
from saatt_mj.errors import RecordingError
from saatt_mj.params import Params
from saatt_mj.recording import EpisodeRecorder, list_episodes, recording_path, resolve_episode
from saatt_mj.view.launcher import HOST, build_command, free_port, main, web_url
from saatt_mj.world2d import World2D

PARAMS = Params()


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A run directory with three real recorded episodes (A*, fast)."""
    from saatt_mj.nav import make_method

    d = tmp_path_factory.mktemp("run")
    for scenario, seed in (("C", 10), ("C", 2), ("A", 0)):
        layout = scenarios.load(scenario).sample(seed)
        rec = EpisodeRecorder(recording_path(d, scenario, "astar", seed), "2d", PARAMS)
        run_episode(World2D(PARAMS.env), make_method("astar", PARAMS), layout, PARAMS, rec)
    return d


def test_lists_episodes_of_a_run_directory(run_dir):
    entries = list_episodes(run_dir)
    assert [e.name for e in entries] == ["A_astar_0", "C_astar_2", "C_astar_10"]  # natural order
    assert [e.index for e in entries] == [0, 1, 2]
    assert all(e.path.parent == run_dir / "recordings" and e.size_bytes > 0 for e in entries)
    assert entries[2].seed == 10 and entries[2].scenario == "C"
    # the recordings folder itself works too
    assert [e.name for e in list_episodes(run_dir / "recordings")] == [e.name for e in entries]


def test_resolves_by_name_or_index(run_dir):
    rec = run_dir / "recordings"
    assert resolve_episode(run_dir, "C_astar_2") == rec / "C_astar_2.rrd"
    assert resolve_episode(run_dir, "C_astar_2.rrd") == rec / "C_astar_2.rrd"
    assert resolve_episode(run_dir, "2") == rec / "C_astar_10.rrd"
    assert resolve_episode(run_dir, -1) == rec / "C_astar_10.rrd"
    assert resolve_episode(rec / "A_astar_0.rrd") == rec / "A_astar_0.rrd"
    with pytest.raises(RecordingError, match="valid names: A_astar_0, C_astar_2, C_astar_10"):
        resolve_episode(run_dir, "C_saatt_3")
    with pytest.raises(RecordingError, match="out of range"):
        resolve_episode(run_dir, 7)
    with pytest.raises(RecordingError, match="choose one with --episode"):
        resolve_episode(run_dir)


def test_main_lists_and_prints_commands(run_dir, capsys):
    assert main([str(run_dir)]) == 0
    out = capsys.readouterr().out
    assert "3 recorded episode(s)" in out and "[  1] C_astar_2" in out
    assert main([str(run_dir), "--episode", "C_astar_10", "--print-command"]) == 0
    out = capsys.readouterr().out
    assert "C_astar_10.rrd" in out and "layout.rbl" in out and f"--bind {HOST}" in out
    assert (
        main(
            [
                str(run_dir),
                "-e",
                "0",
                "--web",
                "--port",
                "19876",
                "--web-port",
                "19090",
                "--print-command",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "--serve-web" in out and f"--bind {HOST}" in out
    assert web_url(19090, 19876) in out and "0.0.0.0" not in out


def test_command_binds_loopback_only(run_dir):
    rrd = run_dir / "recordings" / "A_astar_0.rrd"
    layout = run_dir / "recordings" / "layout.rbl"
    native = build_command(rrd, layout)
    assert native.argv[native.argv.index("--bind") + 1] == "127.0.0.1"
    # the blueprint first: rerun applies an .rbl given after the .rrd only to an open recording
    assert native.argv[-2:] == [str(layout), str(rrd)]
    web = build_command(rrd, layout, web=True, grpc_port=1234, web_port=5678)
    assert web.argv[web.argv.index("--bind") + 1] == "127.0.0.1"
    assert web.url == "http://127.0.0.1:5678/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A1234%2Fproxy"


def test_copied_recording_gets_a_layout(run_dir, tmp_path, capsys):
    copy = tmp_path / "lonely.rrd"
    copy.write_bytes((run_dir / "recordings" / "A_astar_0.rrd").read_bytes())
    assert main([str(copy), "--print-command"]) == 0
    argv = shlex.split(capsys.readouterr().out.splitlines()[0])
    assert argv[-1] == str(copy)
    assert argv[-2].endswith("layout.rbl") and Path(argv[-2]).is_file()


def test_missing_and_corrupt_give_clear_errors(tmp_path, capsys):
    assert main([str(tmp_path / "nope.rrd")]) == 2
    assert "does not exist" in capsys.readouterr().err
    bad = tmp_path / "recordings"
    bad.mkdir()
    (bad / "X_astar_0.rrd").write_text("garbage")
    assert main([str(tmp_path), "-e", "X_astar_0"]) == 2
    assert "corrupt" in capsys.readouterr().err
    empty = tmp_path / "empty_run"
    empty.mkdir()
    assert main([str(empty)]) == 1
    assert "no recordings" in capsys.readouterr().out
    with pytest.raises(RecordingError, match="does not exist"):
        list_episodes(tmp_path / "missing")


def _listening_addresses(port: int) -> set[str]:
    """Local addresses (hex, /proc/net/tcp format) that listen on ``port``."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            parts = line.split()
            addr, hexport = parts[1].rsplit(":", 1)
            if int(hexport, 16) == port and parts[3] == "0A":  # LISTEN
                found.add(addr)
    return found


@pytest.mark.slow
def test_web_viewer_serves_on_loopback_only(run_dir):
    if not Path("/proc/net/tcp").exists():
        pytest.skip("needs Linux /proc/net/tcp")
    grpc, web = free_port(29876), free_port(29090)
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "saatt_mj.view",
            str(run_dir),
            "-e",
            "0",
            "--web",
            "--port",
            str(grpc),
            "--web-port",
            str(web),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        deadline = time.monotonic() + 60
        status = None
        while time.monotonic() < deadline and status is None:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=2) as resp:
                    status = resp.status
            except OSError:
                time.sleep(0.5)
        assert status == 200
        assert _listening_addresses(web) == {"0100007F"}
        assert _listening_addresses(grpc) == {"0100007F"}
    finally:
        proc.terminate()
        out, _ = proc.communicate(timeout=20)
    assert web_url(web, grpc) in out


def test_verify_checks_every_recording(run_dir, tmp_path, capsys):
    assert main([str(run_dir), "--verify"]) == 0
    assert "4 file(s) checked, 0 problem(s)" in capsys.readouterr().out  # 3 episodes + layout.rbl
    bad = tmp_path / "bad_run"
    (bad / "recordings").mkdir(parents=True)
    good = run_dir / "recordings" / "A_astar_0.rrd"
    (bad / "recordings" / "A_astar_0.rrd").write_bytes(good.read_bytes())
    (bad / "recordings" / "C_astar_2.rrd").write_bytes(good.read_bytes()[:3000])
    assert main([str(bad), "--verify"]) == 1
    err = capsys.readouterr().err
    assert "C_astar_2.rrd" in err and "A_astar_0.rrd is" not in err


def test_screenshot_command(run_dir, tmp_path, monkeypatch):
    rrd = run_dir / "recordings" / "A_astar_0.rrd"
    layout = run_dir / "recordings" / "layout.rbl"
    monkeypatch.setenv("DISPLAY", ":99")
    cmd = build_command(rrd, layout, screenshot=tmp_path / "shot.png")
    assert "--screenshot-to" in cmd.argv and cmd.argv[cmd.argv.index("--bind") + 1] == HOST
    monkeypatch.delenv("DISPLAY")
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    import shutil

    from saatt_mj.view.launcher import vulkan_icds

    if shutil.which("xvfb-run") and vulkan_icds():
        headless = build_command(rrd, layout, screenshot=tmp_path / "shot.png")
        assert headless.argv[0].endswith("xvfb-run") and headless.argv[-2:] == [
            "--renderer",
            "vulkan",
        ]
    else:
        with pytest.raises(RecordingError, match="mesa-vulkan-drivers"):
            build_command(rrd, layout, screenshot=tmp_path / "shot.png")


def test_layout_precedes_the_recording_in_every_command(run_dir, tmp_path, monkeypatch):
    rrd = run_dir / "recordings" / "C_astar_2.rrd"
    layout = run_dir / "recordings" / "layout.rbl"
    monkeypatch.setenv("DISPLAY", ":99")
    for kw in (
        {},
        {"web": True, "grpc_port": 1, "web_port": 2},
        {"screenshot": tmp_path / "s.png"},
    ):
        argv = build_command(rrd, layout, **kw).argv
        assert argv.index(str(layout)) < argv.index(str(rrd)), kw


def test_print_command_is_shell_quoted(run_dir, tmp_path, capsys):
    spaced = tmp_path / "a run dir" / "recordings"
    spaced.mkdir(parents=True)
    (spaced / "C_astar_2.rrd").write_bytes((run_dir / "recordings" / "C_astar_2.rrd").read_bytes())
    (spaced / "layout.rbl").write_bytes((run_dir / "recordings" / "layout.rbl").read_bytes())
    assert main([str(spaced.parent), "-e", "C_astar_2", "--print-command"]) == 0
    argv = shlex.split(capsys.readouterr().out.splitlines()[0])
    assert argv[-2:] == [str(spaced / "layout.rbl"), str(spaced / "C_astar_2.rrd")]


def test_headless_screenshot_names_the_missing_packages(run_dir, tmp_path, monkeypatch):
    import saatt_mj.view.launcher as view

    rrd = run_dir / "recordings" / "A_astar_0.rrd"
    layout = run_dir / "recordings" / "layout.rbl"
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(view.shutil, "which", lambda name: None)
    monkeypatch.setattr(view, "vulkan_icds", lambda: [])
    with pytest.raises(RecordingError) as err:
        build_command(rrd, layout, screenshot=tmp_path / "shot.png")
    msg = str(err.value)
    assert "xvfb" in msg and "mesa-vulkan-drivers" in msg and "make viewer-deps" in msg
    monkeypatch.setattr(view.shutil, "which", lambda name: "/usr/bin/xvfb-run")
    with pytest.raises(RecordingError, match="missing: mesa-vulkan-drivers"):
        build_command(rrd, layout, screenshot=tmp_path / "shot.png")
    monkeypatch.setattr(view, "vulkan_icds", lambda: [Path("/x/lvp_icd.json")])
    argv = build_command(rrd, layout, screenshot=tmp_path / "shot.png").argv
    assert argv[0] == "/usr/bin/xvfb-run" and argv[-2:] == ["--renderer", "vulkan"]
