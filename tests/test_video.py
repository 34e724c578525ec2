"""view --video: replay, captions and command are tested without OpenGL; one tiny render
where an offscreen OpenGL (EGL or OSMesa) exists (skipped, with the reason, where not)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from saatt_mj.errors import RecordingError
from saatt_mj.eval.runner import run_suite
from saatt_mj.eval.suite import load_suite, resolve
from saatt_mj.view.launcher import main, video_command
from saatt_mj.view.video import gl_backend, load_replay, srt_cues


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("video") / "run"
    cfg = resolve(
        load_suite("quick"),
        backend="2d",
        scenarios="C",
        methods="saatt",
        seeds="0",
        hypotheses="heuristic",
        record=False,
    )
    assert run_suite(cfg, out, workers=0, progress=False).done == 1
    return out


def test_replay_and_captions(run_dir):
    rep = load_replay(run_dir, "C_saatt_0")
    assert rep.layout.scenario == "C" and rep.layout.seed == 0 and rep.backend == "2d"
    n = len(rep.traj["x"])
    assert len(rep.decisions) in (n - 1, n)
    srt = srt_cues(rep, 0.1, 10.0)
    cues = [c for c in srt.strip().split("\n\n") if c]
    assert len(cues) >= 2
    first = cues[0].splitlines()
    assert first[0] == "1" and first[1].startswith("00:00:00,000 --> ")
    assert rep.decisions[0]["rationale"] in first[2]
    # cues tile the episode and none is longer than 3 s
    last_end = cues[-1].splitlines()[1].split(" --> ")[1]
    assert last_end == f"00:00:{n // 10:02d},{n % 10}00"
    for c in cues:
        a, b = c.splitlines()[1].split(" --> ")
        sec = lambda t: int(t[:2]) * 3600 + int(t[3:5]) * 60 + float(t[6:].replace(",", "."))  # noqa: E731
        assert 0 < sec(b) - sec(a) <= 3.0 + 1e-9


def test_bad_requests_are_clear(run_dir, tmp_path, capsys):
    with pytest.raises(RecordingError, match="valid|does not exist"):
        load_replay(run_dir, "C_saatt_7")
    with pytest.raises(RecordingError):
        load_replay(run_dir, "../etc/passwd")
    with pytest.raises(RecordingError, match="mp4"):
        video_command(run_dir, "C_saatt_0", tmp_path / "x.gif")
    assert main([str(run_dir), "--video", str(tmp_path / "x.mp4")]) == 2
    assert "--episode" in capsys.readouterr().err


def test_missing_gl_names_the_packages(run_dir, tmp_path, monkeypatch):
    import saatt_mj.view.video as video

    monkeypatch.setattr(video, "gl_backend", lambda: None)
    with pytest.raises(RecordingError, match="libegl1.*libosmesa6.*make viewer-deps"):
        video_command(run_dir, "C_saatt_0", tmp_path / "x.mp4")


def _gl_works() -> str | None:
    """Why no render test can run here, or None when an offscreen context opens."""
    gl = gl_backend()
    if gl is None:
        return "no EGL or OSMesa library (apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri)"
    probe = subprocess.run(
        [sys.executable, "-c", "import mujoco; mujoco.GLContext(64, 64).make_current()"],
        env={**__import__("os").environ, "MUJOCO_GL": gl},
        capture_output=True,
        text=True,
        timeout=60,
    )
    if probe.returncode != 0:
        return f"MUJOCO_GL={gl} cannot open a context: {probe.stderr.strip().splitlines()[-1:]}"
    return None


def test_renders_a_short_video(run_dir, tmp_path):
    reason = _gl_works()
    if reason:
        pytest.skip(reason)
    import av

    out = tmp_path / "c.mp4"
    cmd, env = video_command(run_dir, "C_saatt_0", out, fps=10.0, height=96)
    cmd += ["--max-steps", "6"]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    info = json.loads(proc.stdout.strip().splitlines()[-1])
    assert info["frames"] == 6 and info["size"] == [96 + 128, 96 + 112]
    with av.open(str(out)) as c:
        frames = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
    assert len(frames) == 6 and frames[0].shape == (96 + 112, 96 + 128, 3)
    # the views are drawn (not blank) and the caption band holds text
    assert frames[-1][:96].std() > 10 and (frames[-1][96:] > 150).any()
    assert out.with_suffix(".srt").read_text().startswith("1\n00:00:00,000")
    assert np.isfinite(info["render_s"])


def test_interrupted_render_leaves_no_file(run_dir, tmp_path):
    reason = _gl_works()
    if reason:
        pytest.skip(reason)
    import signal

    out = tmp_path / "c.mp4"
    cmd, env = video_command(run_dir, "C_saatt_0", out, fps=10.0, height=96)
    proc = subprocess.Popen(cmd, env=env, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stderr is not None
        line = proc.stderr.readline()  # "frame 0/N": the container is open
        assert line.startswith("frame 0/"), line
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert not out.exists() and not list(tmp_path.glob(".*tmp*"))
