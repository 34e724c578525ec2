"""--executor ray: a local Ray started by the test, and a head node on 127.0.0.1.

One Ray session serves the module (``ray_session``: ``ray.init`` with 2 CPUs, dashboard
off) and one ``ray start --head`` subprocess the head-node tests (``head_node``); both
are stopped by the fixtures, the head node by its own process group only.
"""

from __future__ import annotations

import csv
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

from saatt_mj.eval.executors_ray import (
    LOCAL_RAY_ENV,
    SLOW_START_ENV,
    RayExecutor,
    start_local_ray,
)
from saatt_mj.eval.runner import run_suite
from saatt_mj.eval.store import RunStore, digest
from saatt_mj.eval.suite import load_suite, resolve
from saatt_mj.eval.work import EpisodeKey, WorkerSettings

REPO = Path(__file__).resolve().parents[1]
PLUGINS = Path(__file__).parent / "plugins"
RAY_BIN = Path(sys.executable).with_name("ray")
VOLATILE = {"wall_time_s", "rrd_sha256", "row_sha256"}  # timing; rerun ids in the .rrd
CLI_ARGS = [
    "--backend",
    "2d",
    "--hypotheses",
    "heuristic",
    "--scenarios",
    "B,C",
    "--methods",
    "saatt,astar,sfm",
    "--seeds",
    "0-5",
    "--no-record",
    "--no-report",
    "--no-progress",
]
N_CLI = 2 * 3 * 6


def _cfg(seeds: str = "0-2", methods: str = "saatt,astar,sfm", record: bool = True):
    return resolve(
        load_suite("paper"),
        backend="2d",
        hypotheses="heuristic",
        scenarios="B,C",
        methods=methods,
        seeds=seeds,
        record=record,
    )


def _rows(out: Path) -> dict[tuple[str, str, str], dict[str, str]]:
    rows = RunStore(out).read_rows()
    return {(r["scenario"], r["method"], r["seed"]): r for r in rows}


def _stable(rows: dict) -> dict:
    return {k: {c: v for c, v in r.items() if c not in VOLATILE} for k, r in rows.items()}


def _descendants(root: int) -> set[int]:
    """``root`` and every process below it."""
    parents: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            parents.setdefault(ppid, []).append(int(d.name))
    out, todo = set(), [root]
    while todo:
        pid = todo.pop()
        if pid not in out:
            out.add(pid)
            todo += parents.get(pid, [])
    return out


def _listening(pids: set[int]) -> list[tuple[str, int]]:
    """(address, port) of every listening TCP socket the processes ``pids`` hold."""
    inodes: set[str] = set()
    for pid in pids:
        try:
            for fd in Path(f"/proc/{pid}/fd").iterdir():
                try:
                    target = os.readlink(fd)
                except OSError:
                    continue
                if target.startswith("socket:["):
                    inodes.add(target[8:-1])
        except OSError:
            continue
    found = []
    for table, v6 in (("/proc/net/tcp", False), ("/proc/net/tcp6", True)):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            f = line.split()
            if f[3] != "0A" or f[9] not in inodes:  # 0A: LISTEN
                continue
            hexaddr, hexport = f[1].split(":")
            raw = bytes.fromhex(hexaddr)
            if v6:
                raw = b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4))
                addr = socket.inet_ntop(socket.AF_INET6, raw)
            else:
                addr = socket.inet_ntop(socket.AF_INET, raw[::-1])
            found.append((addr, int(hexport, 16)))
    return found


def _loopback(addr: str) -> bool:
    return addr.startswith("127.") or addr in ("::1", "::ffff:127.0.0.1")


@pytest.fixture(scope="module")
def ray_session(tmp_path_factory):
    """A private Ray in this process (2 CPUs, dashboard off, 127.0.0.1), for the module."""
    import ray

    die_dir = tmp_path_factory.mktemp("die")
    saved = {k: os.environ.get(k) for k in ("PYTHONPATH", "SAATT_TEST_DIE_DIR")}
    os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (str(PLUGINS), saved["PYTHONPATH"]) if p)
    os.environ["SAATT_TEST_DIE_DIR"] = str(die_dir)  # Ray's workers inherit it
    temp = tempfile.mkdtemp(prefix="rt", dir="/tmp")  # short: Ray's socket paths
    try:
        start_local_ray(2, temp_dir=temp)
    finally:
        for k, v in saved.items():  # this process (the driver) never dies on cue
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    yield die_dir
    ray.shutdown()
    shutil.rmtree(temp, ignore_errors=True)


def test_ray_rows_equal_local_and_only_loopback_listens(ray_session, tmp_path):
    import ray

    cfg = _cfg()
    local = run_suite(cfg, tmp_path / "local", workers=0, progress=False)
    assert local.done == 18 and not local.errors
    remote = run_suite(cfg, tmp_path / "ray", progress=False, executor=RayExecutor())
    assert remote.done == 18 and not remote.errors
    ref, got = _rows(tmp_path / "local"), _rows(tmp_path / "ray")
    assert _stable(got) == _stable(ref)
    for sc, m, s in ref:  # trajectories and decisions byte for byte
        for sub, ext in (("trajectories", "npz"), ("decisions", "jsonl")):
            a = (tmp_path / "local" / sub / f"{sc}_{m}_{s}.{ext}").read_bytes()
            b = (tmp_path / "ray" / sub / f"{sc}_{m}_{s}.{ext}").read_bytes()
            assert a == b, (sub, sc, m, s)
        # the recording came back as bytes and was committed with its hash
        rrd = (tmp_path / "ray" / "recordings" / f"{sc}_{m}_{s}.rrd").read_bytes()
        assert len(rrd) > 1000 and digest(rrd) == got[(sc, m, s)]["rrd_sha256"]
    assert not (tmp_path / "ray" / "recordings" / ".partial").exists()
    # one episode in flight at a time gives the same rows again
    one = run_suite(
        _cfg(record=False), tmp_path / "ray1", progress=False, executor=RayExecutor(max_in_flight=1)
    )
    assert one.done == 18
    assert _stable(_rows(tmp_path / "ray1")) == _stable(ref)
    # the executor is not part of the configuration: local and ray runs resume each other
    again = run_suite(cfg, tmp_path / "local", resume=True, progress=False, executor=RayExecutor())
    assert again.ran == 0 and again.done == 18
    # nothing of this Ray listens beyond 127.0.0.1
    assert ray.is_initialized()
    socks = _listening(_descendants(os.getpid()))
    assert len(socks) >= 3, socks  # GCS, raylet, object manager at least
    assert all(_loopback(a) for a, _ in socks), socks


def test_killed_ray_worker_episode_is_rerun_once(ray_session, tmp_path):
    die_dir = ray_session
    sys.path.insert(0, str(PLUGINS))
    try:
        cfg = _cfg(seeds="0-3", methods="dying_planner:DiesOnCue", record=False)
        ref = run_suite(cfg, tmp_path / "local", workers=0, progress=False)  # never dies here
        assert ref.done == 8 and not ref.errors
        out = run_suite(cfg, tmp_path / "ray", progress=False, executor=RayExecutor())
    finally:
        sys.path.remove(str(PLUGINS))
    assert out.done == 8
    rows, want = _rows(tmp_path / "ray"), _stable(_rows(tmp_path / "local"))
    for sc in ("B", "C"):
        # seed 1: its worker died on the first attempt; Ray ran it again on a fresh one
        assert _stable({0: rows[(sc, "dies", "1")]})[0] == want[(sc, "dies", "1")]
        # seed 2 dies on every attempt: after one retry, an error row
        reason = rows[(sc, "dies", "2")]["failure_reason"]
        assert reason.startswith("error: Ray worker lost twice"), reason
        for s in ("0", "3"):
            assert _stable({0: rows[(sc, "dies", s)]})[0] == want[(sc, "dies", s)]
        assert (die_dir / f"{sc}_1.attempts").read_text() == "xx"  # died, then ran
        assert (die_dir / f"{sc}_2.attempts").read_text() == "xx"  # died twice: not a third
    assert len(out.errors) == 2


def test_stop_abandons_in_flight_episodes(ray_session):
    """Once stop is set the executor yields nothing more and returns."""
    cfg = _cfg(seeds="0-5", record=False)
    settings = WorkerSettings.from_config(cfg, None)
    keys = [EpisodeKey(*k) for k in cfg.episodes()]
    stop = threading.Event()
    got = []
    for outcome in RayExecutor().run(settings, keys, stop):
        got.append(outcome)
        if len(got) == 2:
            stop.set()
    assert len(got) == 2


# ------------------------------------------------------------------ a head node
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def head_node(tmp_path_factory):
    """``ray start --head`` on 127.0.0.1 (2 CPUs, no dashboard), stopped by its group."""
    port = _free_port()
    temp = tempfile.mkdtemp(prefix="rh", dir="/tmp")
    env = {**os.environ, **LOCAL_RAY_ENV, **SLOW_START_ENV}
    proc = subprocess.Popen(
        [
            str(RAY_BIN),
            "start",
            "--head",
            "--node-ip-address",
            "127.0.0.1",
            "--port",
            str(port),
            "--num-cpus",
            "2",
            "--include-dashboard=false",
            "--disable-usage-stats",
            "--temp-dir",
            temp,
            "--block",
        ],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        deadline = time.time() + 300
        while True:
            assert proc.poll() is None, proc.stderr.read()
            if len(_listening(_descendants(proc.pid))) >= 3:  # GCS, raylet, object manager
                break
            assert time.time() < deadline, "the head node did not start in 300 s"
            time.sleep(0.5)
        yield f"127.0.0.1:{port}", proc
    finally:
        for sig in (signal.SIGTERM, signal.SIGKILL):
            try:
                os.killpg(proc.pid, sig)
            except ProcessLookupError:
                break
            try:
                proc.wait(timeout=20)
                break
            except subprocess.TimeoutExpired:
                continue
        shutil.rmtree(temp, ignore_errors=True)


def _cli(out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "saatt_mj.eval", *CLI_ARGS, "--out", str(out), *extra],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def _n_rows(path: Path) -> int:
    try:
        with open(path) as f:
            return max(0, sum(1 for _ in csv.reader(f)) - 1)
    except OSError:
        return 0


def test_head_node_kill_driver_then_resume(head_node, tmp_path):
    address, proc = head_node
    socks = _listening(_descendants(proc.pid))
    assert len(socks) >= 3 and all(_loopback(a) for a, _ in socks), socks
    ref = tmp_path / "local"
    cfg = resolve(
        load_suite("paper"),
        backend="2d",
        hypotheses="heuristic",
        scenarios="B,C",
        methods="saatt,astar,sfm",
        seeds="0-5",
        record=False,
    )
    run_suite(cfg, ref, workers=0, progress=False)
    out = tmp_path / "ray"
    driver = _cli(out, "--executor", "ray", "--ray-address", address)
    deadline = time.time() + 180
    while _n_rows(out / "episodes.csv") < 3:
        assert driver.poll() is None, driver.communicate()[1]
        assert time.time() < deadline
        time.sleep(0.01)
    os.killpg(driver.pid, signal.SIGKILL)  # the driver (and anything in its group)
    driver.wait(timeout=30)
    partial = _rows(out)
    assert 3 <= len(partial) < N_CLI, "the driver was not killed mid-run"
    again = _cli(out, "--executor", "ray", "--ray-address", address, "--resume")
    _, err = again.communicate(timeout=300)
    assert again.returncode == 0, err
    rows = _rows(out)
    assert len(rows) == N_CLI
    assert _stable(rows) == _stable(_rows(ref))
    for k, r in partial.items():  # what was finished before the kill is kept as it was
        assert rows[k] == r
    meta = RunStore(out).read_run_json()
    assert meta["status"] == "complete" and meta["executor"] == "ray"
    assert meta["config_hash"] == RunStore(ref).read_run_json()["config_hash"]


def test_ray_flags_are_checked_up_front(tmp_path):
    for extra, text in (
        (["--ray-address", "auto"], "--ray-address only works with --executor ray"),
        (["--executor", "ray", "--ray-address", "nohost"], "expected auto or HOST:PORT"),
        (["--executor", "ray", "--workers", "0"], "--workers 0 runs in this process"),
    ):
        res = subprocess.run(
            [
                sys.executable,
                "-m",
                "saatt_mj.eval",
                *CLI_ARGS,
                "--out",
                str(tmp_path / "x"),
                *extra,
            ],
            cwd=REPO,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert res.returncode == 2 and text in res.stderr, res.stderr
        assert not (tmp_path / "x").exists()


def test_sweep_through_ray_equals_local(ray_session, tmp_path):
    from saatt_mj.eval.executors import InProcessExecutor
    from saatt_mj.sweep.run import point_dir, run_sweep
    from saatt_mj.sweep.spec import load_sweep

    path = tmp_path / "s.toml"
    path.write_text(
        'name = "tiny"\nsuite = "quick"\n[base]\nbackend = "2d"\nhypotheses = "heuristic"\n'
        'scenarios = ["C"]\nmethods = ["saatt", "sfm"]\nseeds = "0-2"\nrecord = false\n'
        '[vary]\n"planner.d_stop_m" = [0.3]\n'
    )
    sweep = load_sweep(path)
    ex = RayExecutor()
    res = run_sweep(sweep, tmp_path / "ray", ex, progress=False, points_at_once=2)
    assert res.complete == 2 and not res.errors
    run_sweep(sweep, tmp_path / "local", InProcessExecutor(), progress=False)
    for pt in sweep.points:
        got = _stable(_rows(point_dir(tmp_path / "ray", pt)))
        assert len(got) == 6 and got == _stable(_rows(point_dir(tmp_path / "local", pt)))
