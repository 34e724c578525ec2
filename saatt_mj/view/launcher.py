"""Open recorded episodes in the rerun viewer with the run's default layout.

``python -m saatt_mj.view PATH`` where PATH is a recording (``.rrd``) or a run directory
(its episodes are ``DIR/recordings/*.rrd``; without ``--episode`` they are listed).
``--web`` serves the web viewer on 127.0.0.1 only and prints its address.
"""

from __future__ import annotations

import argparse
import os
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

from saatt_mj.errors import RecordingError
from saatt_mj.recording.reader import format_listing, layout_for, list_episodes, resolve_episode

HOST = "127.0.0.1"
DEFAULT_GRPC_PORT = 9876
DEFAULT_WEB_PORT = 9090

__all__ = [
    "HOST",
    "ViewCommand",
    "build_command",
    "list_episodes",
    "main",
    "rerun_executable",
    "web_url",
]


def rerun_executable() -> list[str]:
    """The rerun CLI: the binary bundled with rerun-sdk (``rerun_cli/rerun``, or
    ``$RERUN_CLI_PATH``), run directly so that stopping it stops the viewer; else the
    ``rerun`` script beside this Python (the venv's), else one on PATH."""
    override = os.environ.get("RERUN_CLI_PATH")
    if override and Path(override).is_file():
        return [override]
    try:
        import rerun_cli

        bundled = Path(rerun_cli.__file__).with_name("rerun")
        if bundled.is_file() and os.access(bundled, os.X_OK):
            return [str(bundled)]
    except ImportError:
        pass
    beside = Path(sys.executable).with_name("rerun")
    if beside.is_file():
        return [str(beside)]
    found = shutil.which("rerun")
    if found:
        return [found]
    return [sys.executable, "-m", "rerun"]


VIEWER_DEPS_HINT = "sudo apt-get install xvfb mesa-vulkan-drivers"
VULKAN_ICD_DIRS = ("/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d", "/usr/local/share/vulkan/icd.d")


def vulkan_icds() -> list[Path]:
    """Vulkan driver manifests (ICDs) installed on this machine: rerun's headless
    renderer needs one (on a machine without a GPU, Mesa's lavapipe ``lvp_icd*.json``).
    ``$VK_ICD_FILENAMES`` / ``$VK_DRIVER_FILES`` are honoured."""
    listed = os.environ.get("VK_DRIVER_FILES") or os.environ.get("VK_ICD_FILENAMES")
    if listed:
        return [Path(f) for f in listed.split(os.pathsep) if Path(f).is_file()]
    return sorted(f for d in VULKAN_ICD_DIRS if Path(d).is_dir() for f in Path(d).glob("*.json"))


def free_port(preferred: int) -> int:
    """``preferred`` if it is free on 127.0.0.1, else a free port chosen by the OS."""
    for port in (preferred, 0):
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            try:
                s.bind((HOST, port))
            except OSError:
                continue
            return int(s.getsockname()[1])
    raise RecordingError(f"no free TCP port on {HOST}")


def web_url(web_port: int, grpc_port: int) -> str:
    """The address that opens the web viewer connected to our gRPC server."""
    proxy = f"rerun+http://{HOST}:{grpc_port}/proxy"
    return f"http://{HOST}:{web_port}/?url={quote(proxy, safe='')}"


@dataclass(frozen=True)
class ViewCommand:
    """What ``view`` runs: the command line, the recording and layout, and the web address."""

    argv: list[str]
    recording: Path
    layout: Path
    url: str | None = None


def ensure_layout(recording: Path) -> Path:
    """The run's ``layout.rbl`` beside the recording, or a freshly written one in a
    temporary folder when the recording was copied out of its run."""
    found = layout_for(recording)
    if found is not None:
        return found
    from saatt_mj.recording.blueprint import save_layout

    return save_layout(Path(tempfile.mkdtemp(prefix="saatt_layout_")))


def build_command(
    recording: Path,
    layout: Path,
    web: bool = False,
    grpc_port: int | None = None,
    web_port: int | None = None,
    screenshot: Path | None = None,
) -> ViewCommand:
    """The rerun command line that shows ``recording`` with ``layout``.

    Every server rerun starts (the viewer's gRPC server, the web viewer's HTTP server) is
    bound to 127.0.0.1: rerun itself would bind 0.0.0.0.
    """
    exe = rerun_executable()
    # The blueprint must come first: rerun applies a .rbl given after the .rrd only to
    # a recording that is already open, and shows its automatic grid otherwise.
    files = [str(layout), str(recording)]
    if web:
        g = grpc_port if grpc_port is not None else free_port(DEFAULT_GRPC_PORT)
        w = web_port if web_port is not None else free_port(DEFAULT_WEB_PORT)
        argv = exe + [
            "--serve-web",
            "--bind",
            HOST,
            "--port",
            str(g),
            "--web-viewer-port",
            str(w),
            *files,
        ]
        return ViewCommand(argv, recording, layout, web_url(w, g))
    port = str(grpc_port) if grpc_port is not None else "auto"
    argv = exe + ["--bind", HOST, "--port", port, *files]
    if screenshot is not None:
        # one frame of the native viewer, then quit; without a display, inside xvfb-run
        # (a software renderer needs Vulkan: Mesa's lavapipe, package mesa-vulkan-drivers)
        argv = exe + [
            "--bind",
            HOST,
            "--port",
            port,
            "--window-size",
            "1800x1000",
            "--screenshot-to",
            str(screenshot),
            *files,
        ]
        if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
            xvfb = shutil.which("xvfb-run")
            missing = [] if xvfb else ["xvfb"]
            if not vulkan_icds():
                missing.append("mesa-vulkan-drivers")
            if missing:
                raise RecordingError(
                    "--screenshot without a display needs xvfb-run and a Vulkan driver "
                    f"(Mesa's software lavapipe); missing: {', '.join(missing)}. Install with "
                    f"`{VIEWER_DEPS_HINT}` (or `make viewer-deps`)"
                )
            # a screen larger than the window keeps the pointer (at its centre) off the viewer
            argv = [xvfb, "-a", "-s", "-screen 0 3840x2400x24", *argv, "--renderer", "vulkan"]
    return ViewCommand(argv, recording, layout)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m saatt_mj.view",
        description="Open a recorded episode in the rerun viewer with the run's default layout.",
    )
    p.add_argument(
        "path", type=Path, help="a recording (.rrd) or a run directory (DIR/recordings/*.rrd)"
    )
    p.add_argument(
        "--episode", "-e", help="episode name (e.g. C_saatt_3) or index from the listing"
    )
    p.add_argument("--list", action="store_true", help="list the run's episodes and exit")
    p.add_argument(
        "--web", action="store_true", help=f"serve the web viewer on {HOST} and print its address"
    )
    p.add_argument(
        "--port",
        type=int,
        default=None,
        help="gRPC port of rerun's server (default: 9876 or a free one)",
    )
    p.add_argument(
        "--web-port",
        type=int,
        default=None,
        help="HTTP port of the web viewer (default: 9090 or a free one)",
    )
    p.add_argument(
        "--print-command", action="store_true", help="print the rerun command instead of running it"
    )
    p.add_argument(
        "--screenshot",
        type=Path,
        metavar="PNG",
        help="save a screenshot of the viewer with the layout, then exit",
    )
    p.add_argument(
        "--video",
        type=Path,
        metavar="MP4",
        help="render the episode offscreen with MuJoCo (top-down + chase camera, decisions as "
        "burned-in captions and MP4.srt) and exit; needs an offscreen OpenGL (make viewer-deps)",
    )
    p.add_argument(
        "--fps",
        type=float,
        default=10.0,
        help="--video frames per second; one frame per 0.1 s control step, 10 = real time",
    )
    p.add_argument(
        "--video-height", type=int, default=480, help="--video: height of the camera views (px)"
    )
    p.add_argument(
        "--verify",
        action="store_true",
        help="check every recording of the run (or the one file) with rerun's reader and "
        "`rerun rrd verify`, then exit",
    )
    return p


def _hash_problems(path: Path, files: list[Path]) -> list[str]:
    """Recordings whose bytes differ from the hash their run's episodes.csv recorded."""
    from saatt_mj.eval.integrity import recording_problems

    base = path if path.is_dir() else path.parent
    for run_dir in (base, base.parent):
        if (run_dir / "episodes.csv").is_file():
            return recording_problems(run_dir, files)
    return []


def verify(path: Path) -> tuple[list[Path], list[str]]:
    """Validate a recording, or every recording and the layout of a run directory.

    Returns the files checked and one message per problem (empty when all are good).
    """
    from saatt_mj.recording.reader import validate_recording

    if path.is_dir():
        files = [e.path for e in list_episodes(path)]
        layout = (path / "recordings" if (path / "recordings").is_dir() else path) / "layout.rbl"
        extra = [layout] if layout.is_file() else []
        problems = [] if files else [f"no recordings in {path}"]
    else:
        files, extra, problems = [path], [], []
    for f in files:
        try:
            validate_recording(f)
        except RecordingError as exc:
            problems.append(str(exc))
    problems += _hash_problems(path, files)
    checked = files + extra
    if checked:
        proc = subprocess.run(
            [*rerun_executable(), "rrd", "verify", *map(str, checked)],
            capture_output=True,
            text=True,
        )
        if proc.returncode != 0:
            problems.append(f"rerun rrd verify failed: {(proc.stderr or proc.stdout).strip()}")
    return checked, problems


VIDEO_GL_HINT = (
    "sudo apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri (EGL) or libosmesa6 (OSMesa)"
)


def video_command(
    run_dir: Path, episode: str, out: Path, fps: float = 10.0, height: int = 480
) -> tuple[list[str], dict[str, str]]:
    """The subprocess (and its environment) that renders ``episode`` of ``run_dir`` to
    ``out``: MuJoCo picks its OpenGL backend at import, so the renderer runs in a fresh
    interpreter with ``MUJOCO_GL`` set (egl, else osmesa)."""
    from saatt_mj.view.video import gl_backend

    if not run_dir.is_dir():
        raise RecordingError(f"--video needs a run directory, but {run_dir} is not one")
    if out.suffix.lower() != ".mp4":
        raise RecordingError(f"--video {out}: expected an .mp4 file")
    if not (1.0 <= fps <= 120.0):
        raise RecordingError(f"--fps must lie in [1, 120], got {fps}")
    if not (64 <= height <= 2160):
        raise RecordingError(f"--video-height must lie in [64, 2160], got {height}")
    gl = gl_backend()
    if gl is None:
        raise RecordingError(
            f"--video renders offscreen with MuJoCo and found no EGL or OSMesa library; "
            f"install one with `{VIDEO_GL_HINT}` (or `make viewer-deps`)"
        )
    env = {**os.environ, "MUJOCO_GL": gl}
    if gl == "osmesa":
        env.setdefault("PYOPENGL_PLATFORM", "osmesa")
    argv = [
        sys.executable,
        "-m",
        "saatt_mj.view.video",
        str(run_dir),
        "--episode",
        str(episode),
        "--video",
        str(out),
        "--fps",
        str(fps),
        "--height",
        str(height),
        "--progress",
    ]
    return argv, env


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.video is not None:
        if args.episode is None:
            print("error: --video needs --episode NAME", file=sys.stderr)
            return 2
        try:
            cmd, env = video_command(
                args.path, args.episode, args.video, args.fps, args.video_height
            )
        except RecordingError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        if args.print_command:
            print(f"MUJOCO_GL={env['MUJOCO_GL']} {shlex.join(cmd)}")
            return 0
        return subprocess.run(cmd, env=env).returncode
    if args.verify:
        try:
            checked, problems = verify(args.path)
        except RecordingError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        for msg in problems:
            print(f"error: {msg}", file=sys.stderr)
        print(f"{len(checked)} file(s) checked, {len(problems)} problem(s)")
        return 1 if problems else 0
    try:
        path: Path = args.path
        if path.is_dir() and (args.list or args.episode is None):
            entries = list_episodes(path)
            if args.list or len(entries) != 1:
                print(format_listing(entries, path))
                return 0 if entries else 1
        elif args.list:
            raise RecordingError(f"--list needs a run directory, but {path} is not a directory")
        recording = resolve_episode(path, args.episode)
        layout = ensure_layout(recording)
        if args.screenshot is not None and args.web:
            raise RecordingError("--screenshot and --web exclude each other")
        cmd = build_command(
            recording,
            layout,
            web=args.web,
            grpc_port=args.port,
            web_port=args.web_port,
            screenshot=args.screenshot,
        )
    except RecordingError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.print_command:
        print(shlex.join(cmd.argv))
        if cmd.url:
            print(cmd.url)
        return 0
    print(f"opening {cmd.recording} with layout {cmd.layout}", flush=True)
    if cmd.url:
        print(f"web viewer (127.0.0.1 only): {cmd.url}", flush=True)
        print("press Ctrl-C to stop the server", flush=True)
    try:
        proc = subprocess.Popen(cmd.argv)
    except OSError as exc:
        print(f"error: could not start rerun ({cmd.argv[0]}): {exc}", file=sys.stderr)
        return 2

    def _stop(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, _stop)
    try:
        return proc.wait()
    except KeyboardInterrupt:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
        return 0
    finally:
        signal.signal(signal.SIGTERM, previous)
