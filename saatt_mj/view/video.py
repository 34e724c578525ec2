"""Render an episode of a run to a video with MuJoCo's offscreen renderer.

``python -m saatt_mj.view RUN --episode NAME --video out.mp4`` (which runs this module in
a subprocess with ``MUJOCO_GL`` set: MuJoCo picks its OpenGL backend at import) replays
the episode's trajectory (``trajectories/NAME.npz``) in the MuJoCo scene of its layout:
the chair's pose per control step (wheels turned by the driven distance), every
pedestrian at its recorded position facing where it walks, the path driven so far and
the goal. Two cameras side by side: a fixed top-down view of the room and a chase camera
behind the chair. Below them a caption band burned into the frames: episode, time, speed,
and the decision of that step (its rationale; SAATT's chosen intents and a marker at each
hypothesis refresh). The same captions go to ``out.srt`` beside the video (a subtitle
track players load next to the file).

Works for runs of every world: a 2D run is replayed in the MuJoCo scene of the same layout
(simple pedestrians; articulated ones are drawn as their simple bodies). One video frame
per control step (0.1 s): ``--fps 10`` is real time. Encoded with PyAV (FFmpeg's H.264,
yuv420p) so any player and slide tool opens it.

Speed (software rendering): docs/recording.md gives the measured time of a 100 s episode.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from saatt_mj.errors import RecordingError

CAPTION_PX = 112
FONT_SIZE_PX = 15
TRAIL_POINTS = 150


@dataclass(frozen=True)
class EpisodeReplay:
    """What a video shows of one episode: its layout, trajectory and decisions."""

    name: str
    backend: str
    layout: Any
    params: Any
    traj: dict[str, np.ndarray]
    decisions: list[dict[str, Any]]


def gl_backend() -> str | None:
    """The offscreen OpenGL MuJoCo can use here: ``egl`` or ``osmesa`` (None: neither)."""
    import ctypes.util

    wanted = os.environ.get("MUJOCO_GL", "").lower()
    if wanted in ("egl", "osmesa", "glfw"):
        return wanted
    if ctypes.util.find_library("EGL"):
        return "egl"
    if ctypes.util.find_library("OSMesa"):
        return "osmesa"
    return None


def load_replay(run_dir: Path, name: str) -> EpisodeReplay:
    """The episode ``name`` of ``run_dir`` (a RecordingError naming what is missing)."""
    from saatt_mj import scenarios
    from saatt_mj.eval.store import RunStore, episode_name
    from saatt_mj.names import check_episode_name
    from saatt_mj.params import Params, params_from_dict

    run_dir = Path(run_dir)
    try:
        check_episode_name(name, "--episode")
    except Exception as exc:  # noqa: BLE001 - ConfigError: a name, never a path
        raise RecordingError(str(exc)) from exc
    npz = run_dir / "trajectories" / f"{name}.npz"
    if not npz.is_file():
        have = sorted(p.stem for p in (run_dir / "trajectories").glob("*.npz"))
        listing = ", ".join(have[:30]) + (" ..." if len(have) > 30 else "")
        raise RecordingError(f"{npz} does not exist; episodes of {run_dir}: {listing or 'none'}")
    store = RunStore(run_dir)
    rows = store.read_rows()
    row = next(
        (r for r in rows if episode_name(r["scenario"], r["method"], r["seed"]) == name), None
    )
    if row is None:
        raise RecordingError(f"{run_dir}/episodes.csv has no row for episode {name}")
    rj = store.read_run_json() or {}
    cfg = rj.get("config", {})
    src = (cfg.get("scenario_sources") or {}).get(row["scenario"], row["scenario"])
    try:
        layout = scenarios.load(src).sample(int(row["seed"]))
        params = params_from_dict(cfg.get("param_overrides") or {}) if cfg else Params()
    except Exception as exc:  # noqa: BLE001 - the run's scenario moved or changed
        raise RecordingError(f"cannot rebuild the layout of {name} from {src}: {exc}") from exc
    with np.load(npz) as d:
        traj = {k: d[k] for k in d.files}
    decisions = []
    jsonl = run_dir / "decisions" / f"{name}.jsonl"
    if jsonl.is_file():
        for line in jsonl.read_text().splitlines():
            try:
                decisions.append(json.loads(line))
            except json.JSONDecodeError:
                continue
    return EpisodeReplay(name, row.get("backend", "?"), layout, params, traj, decisions)


def _caption_lines(rep: EpisodeReplay, k: int, dt: float, width_chars: int) -> list[str]:
    t = rep.traj
    head = (
        f"{rep.name} ({rep.backend})   t = {k * dt:5.1f} s   v = {float(t['v'][k]):.2f} m/s"
        f"   omega = {float(t['omega'][k]):+.2f} rad/s"
    )
    lines = [head]
    if rep.decisions:
        d = rep.decisions[min(k, len(rep.decisions) - 1)]
        refresh = next(
            (
                j
                for j in range(min(k, len(rep.decisions) - 1), max(-1, k - 10), -1)
                if rep.decisions[j].get("llm_called")
            ),
            None,
        )
        from saatt_mj.eval.figures_scene import _chosen_text

        intents, why = _chosen_text(d)
        plan = d.get("plan") if isinstance(d.get("plan"), dict) else {}
        if not intents and plan.get("chosen_intents"):  # SAATT's hypothesis in force
            intents = ", ".join(f"ped {i}: {v}" for i, v in plan["chosen_intents"].items())
            groups = plan.get("chosen_groups") or []
            if groups:
                intents += "; groups " + " ".join("{" + ",".join(map(str, g)) + "}" for g in groups)
        intents = intents.replace("constant_velocity", "const. vel.")
        why = d.get("rationale") or why
        tag = "[hypothesis refresh] " if refresh is not None else ""
        if intents:
            lines += textwrap.wrap(f"{tag}chosen: {intents}", width_chars)[:1]
            tag = ""
        lines += textwrap.wrap(tag + (why or ""), width_chars)[:2]
    return lines


def srt_cues(rep: EpisodeReplay, dt: float, fps: float, max_cue_s: float = 3.0) -> str:
    """SubRip captions of the decisions: a new cue when the rationale changes in words (not
    just in its numbers: "2.9 m clearance" -> "2.8 m") or after ``max_cue_s`` of video."""
    import re

    def stamp(s: float) -> str:
        ms = int(round(s * 1000))
        return f"{ms // 3600000:02d}:{ms // 60000 % 60:02d}:{ms // 1000 % 60:02d},{ms % 1000:03d}"

    def words(text: str) -> str:
        return re.sub(r"[-+]?\d+(\.\d+)?", "#", text)

    n = len(rep.traj["x"])
    spf = 1.0 / fps  # seconds of video per frame (= per control step)
    longest = max(1, int(round(max_cue_s / spf)))
    cues: list[tuple[int, int, str]] = []
    start, text = 0, ""
    for k in range(n + 1):
        cur = ""
        if k < n and rep.decisions:
            cur = rep.decisions[min(k, len(rep.decisions) - 1)].get("rationale") or ""
        if k == n or words(cur) != words(text) or k - start >= longest:
            if text:
                cues.append((start, k, text))
            start, text = k, cur
    return "".join(
        f"{i}\n{stamp(a * spf)} --> {stamp(b * spf)}\n{txt}\n\n"
        for i, (a, b, txt) in enumerate(cues, 1)
    )


class Scene:
    """The MuJoCo scene of a layout, posed from a recorded trajectory."""

    def __init__(self, rep: EpisodeReplay) -> None:
        from dm_control import mjcf

        from saatt_mj.physics.options import PhysicsOptions
        from saatt_mj.physics.world import make_environment

        opts = PhysicsOptions(articulated_pedestrians=False)
        self.env = make_environment(rep.layout, options=opts, seed=rep.layout.seed)
        self.env.reset()
        self.task = self.env.task
        self.physics = self.env.physics
        ph, task = self.physics, self.task
        free = mjcf.get_frame_freejoint(task.wheelchair.mjcf_model)
        self._free = ph.bind(free)
        qpos = np.array(self._free.qpos, float)
        self._z0, self._q0 = float(qpos[2]), qpos[3:7].copy()
        ref = ph.data.site_xpos[task._ref_site_id][:2]
        th0 = float(rep.layout.start[2])
        c, s = math.cos(-th0), math.sin(-th0)
        off = ref - qpos[:2]
        self._ref_local = np.array([c * off[0] - s * off[1], s * off[0] + c * off[1]])
        self._th0 = th0
        wc = task.wheelchair
        self._wheels = [
            ph.bind(j)
            for j in wc.mjcf_model.find_all("joint")
            if j.name
            in (
                "left_wheel",
                "right_wheel",
            )
        ]
        self._wheel_r, self._track = float(wc.wheel_radius_m), float(wc.track_m)
        self._peds = [ph.bind(p.joints) for p in task.pedestrians]
        self._phi = np.zeros(2)

    def pose(
        self,
        x: float,
        y: float,
        theta: float,
        v: float,
        omega: float,
        dt: float,
        ped_xy: np.ndarray,
        ped_yaw: np.ndarray,
    ) -> None:
        import mujoco

        c, s = math.cos(theta), math.sin(theta)
        rx, ry = self._ref_local
        pos = [x - (c * rx - s * ry), y - (s * rx + c * ry), self._z0]
        dq = np.zeros(4)
        mujoco.mju_axisAngle2Quat(dq, np.array([0.0, 0.0, 1.0]), theta - self._th0)
        quat = np.zeros(4)
        mujoco.mju_mulQuat(quat, dq, self._q0)
        self._free.qpos = np.concatenate([pos, quat])
        half = 0.5 * omega * self._track
        self._phi += np.array([v - half, v + half]) / self._wheel_r * dt
        for j, phi in zip(self._wheels, self._phi, strict=False):
            j.qpos = phi
        for j, b in enumerate(self._peds):
            if j < len(ped_xy):
                b.qpos = [ped_xy[j][0], ped_xy[j][1], ped_yaw[j]]
        mujoco.mj_kinematics(self.physics.model.ptr, self.physics.data.ptr)


def _ped_yaws(ped_xy: np.ndarray, layout: Any) -> np.ndarray:
    """(T, N) facing per step: the walking direction, held while standing."""
    T, N = ped_xy.shape[:2]
    out = np.zeros((T, N))
    for j in range(N):
        f = layout.pedestrians[j].facing_rad if j < len(layout.pedestrians) else None
        yaw = float(f) if f is not None else 0.0
        for k in range(T):
            if k + 1 < T:
                d = ped_xy[k + 1, j] - ped_xy[k, j]
                if np.hypot(*d) > 0.01:
                    yaw = math.atan2(d[1], d[0])
            out[k, j] = yaw
    return out


def _add_markers(scene: Any, goal: tuple[float, float], tol: float, trail: np.ndarray) -> None:
    """The goal disc and the driven path as extra geoms in the MuJoCo scene."""
    import mujoco

    def add(kind: int, size: Any, pos: Any, rgba: Any) -> Any:
        if scene.ngeom >= scene.maxgeom:
            return None
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(
            g,
            kind,
            np.asarray(size, float),
            np.asarray(pos, float),
            np.eye(3).ravel(),
            np.asarray(rgba, np.float32),
        )
        scene.ngeom += 1
        return g

    add(
        mujoco.mjtGeom.mjGEOM_CYLINDER,
        [tol, 0.005, 0],
        [goal[0], goal[1], 0.006],
        [0.1, 0.8, 0.2, 0.45],
    )
    pts = trail[-TRAIL_POINTS:]
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        if np.hypot(*(b - a)) < 1e-4:
            continue
        g = add(mujoco.mjtGeom.mjGEOM_CAPSULE, [0.03, 0, 0], [0, 0, 0], [0.3, 0.7, 1.0, 0.9])
        if g is not None:
            mujoco.mjv_connector(
                g,
                mujoco.mjtGeom.mjGEOM_CAPSULE,
                0.03,
                np.array([a[0], a[1], 0.03]),
                np.array([b[0], b[1], 0.03]),
            )


def _font(size: int) -> Any:
    from PIL import ImageFont

    try:
        import matplotlib

        path = Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSans.ttf"
        return ImageFont.truetype(str(path), size)
    except Exception:  # noqa: BLE001 - any font will do
        return ImageFont.load_default()


def render_video(
    run_dir: Path,
    name: str,
    out: Path,
    fps: float = 10.0,
    height: int = 480,
    max_steps: int | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """Write ``out`` (mp4) and ``out.srt``; returns frames, size and seconds taken."""
    import time

    import av
    import mujoco
    from PIL import Image, ImageDraw

    t0 = time.perf_counter()
    rep = load_replay(run_dir, name)
    traj = rep.traj
    n = len(traj["x"]) if max_steps is None else min(len(traj["x"]), int(max_steps))
    dt = float(traj["t"][1] - traj["t"][0]) if len(traj["t"]) > 1 else rep.params.env.dt_s
    scene = Scene(rep)
    model, data = scene.physics.model.ptr, scene.physics.data.ptr
    h = int(height) // 2 * 2
    w_top = h
    w_chase = int(round(h * 4 / 3)) // 2 * 2
    width = w_top + w_chase
    total_h = h + CAPTION_PX
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, w_chase)
    model.vis.global_.offheight = max(model.vis.global_.offheight, h)
    top = mujoco.Renderer(model, h, w_top)
    chase = mujoco.Renderer(model, h, w_chase)
    W, H = rep.layout.room_width_m, rep.layout.room_height_m
    cam_top = mujoco.MjvCamera()
    cam_top.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam_top.lookat[:] = [W / 2, H / 2, 0.0]
    cam_top.distance = 1.25 * max(W, H) / (2 * math.tan(math.radians(45 / 2)))
    cam_top.elevation, cam_top.azimuth = -90.0, 90.0
    cam_chase = mujoco.MjvCamera()
    cam_chase.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam_chase.distance, cam_chase.elevation = 3.6, -22.0
    ped_xy = traj["ped_xy"] if traj["ped_xy"].ndim == 3 else np.zeros((len(traj["x"]), 0, 2))
    yaws = _ped_yaws(ped_xy, rep.layout)
    font, small = _font(FONT_SIZE_PX + 1), _font(FONT_SIZE_PX)
    chars = int(width / (0.55 * FONT_SIZE_PX))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.stem}.tmp{out.suffix or '.mp4'}")
    container = av.open(str(tmp), mode="w")
    stream = container.add_stream(
        "libx264" if "libx264" in av.codecs_available else "mpeg4", rate=int(round(fps))
    )
    stream.width, stream.height, stream.pix_fmt = width, total_h, "yuv420p"
    stream.options = {"crf": "23", "preset": "veryfast"} if stream.codec.name == "libx264" else {}
    chase_az = math.degrees(float(traj["theta"][0]))
    xy = np.stack([traj["x"], traj["y"]], axis=1)
    try:
        for k in range(n):
            scene.pose(
                float(traj["x"][k]),
                float(traj["y"][k]),
                float(traj["theta"][k]),
                float(traj["v"][k]),
                float(traj["omega"][k]),
                dt if k else 0.0,
                ped_xy[k],
                yaws[k],
            )
            # the chase camera follows the heading smoothly (no jitter on small turns)
            target = math.degrees(float(traj["theta"][k]))
            chase_az += ((target - chase_az + 180.0) % 360.0 - 180.0) * 0.25
            cam_chase.azimuth = chase_az
            cam_chase.lookat[:] = [traj["x"][k], traj["y"][k], 0.7]
            frames = []
            for renderer, cam in ((top, cam_top), (chase, cam_chase)):
                renderer.update_scene(data, camera=cam)
                renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
                renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
                _add_markers(
                    renderer.scene, rep.layout.goal, rep.params.env.goal_tolerance_m, xy[: k + 1]
                )
                frames.append(renderer.render())
            img = Image.new("RGB", (width, total_h), (18, 18, 22))
            img.paste(Image.fromarray(frames[0]), (0, 0))
            img.paste(Image.fromarray(frames[1]), (w_top, 0))
            draw = ImageDraw.Draw(img)
            draw.text((8, 6), "top-down", fill=(230, 230, 230), font=small)
            draw.text((w_top + 8, 6), "chase", fill=(230, 230, 230), font=small)
            for i, line in enumerate(_caption_lines(rep, k, dt, chars)):
                draw.text(
                    (10, h + 8 + i * (FONT_SIZE_PX + 8)),
                    line,
                    fill=(255, 255, 255) if i == 0 else (200, 230, 200),
                    font=font if i == 0 else small,
                )
            frame = av.VideoFrame.from_ndarray(np.asarray(img), format="rgb24")
            for packet in stream.encode(frame):
                container.mux(packet)
            if progress and k % 50 == 0:
                print(f"frame {k}/{n}", file=sys.stderr, flush=True)
        for packet in stream.encode():
            container.mux(packet)
    except BaseException:  # interrupted or failed: no half video left behind
        container.close()
        tmp.unlink(missing_ok=True)
        raise
    else:
        container.close()
    finally:
        top.close()
        chase.close()
        scene.env.close()
    tmp.replace(out)
    srt = out.with_suffix(".srt")
    srt.write_text(srt_cues(rep, dt, fps))
    return {
        "video": str(out),
        "captions": str(srt),
        "frames": n,
        "size": [width, total_h],
        "episode_s": round(n * dt, 2),
        "render_s": round(time.perf_counter() - t0, 2),
    }


def main(argv: list[str] | None = None) -> int:
    import signal

    # SIGTERM (view's Ctrl-C, a killed job) unwinds like Ctrl-C: the temporary file goes
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    p = argparse.ArgumentParser(prog="python -m saatt_mj.view.video")
    p.add_argument("run_dir", type=Path)
    p.add_argument("--episode", "-e", required=True)
    p.add_argument("--video", type=Path, required=True)
    p.add_argument("--fps", type=float, default=10.0)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--max-steps", type=int, default=None)
    p.add_argument("--progress", action="store_true")
    args = p.parse_args(argv)
    try:
        info = render_video(
            args.run_dir,
            args.episode,
            args.video,
            args.fps,
            args.height,
            args.max_steps,
            args.progress,
        )
    except RecordingError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"interrupted: no video written to {args.video}", file=sys.stderr)
        return 130
    print(json.dumps(info))
    return 0


if __name__ == "__main__":
    sys.exit(main())
