"""The one place that writes rerun recordings (``.rrd``): :class:`EpisodeRecorder`.

An :class:`EpisodeRecorder` is an ``EpisodeObserver``: during the episode it only keeps
references to the observations and decisions and, where the world has a scene of its
own (``World.scene()``: the MuJoCo bodies and geoms), copies of the bodies' poses and
the world's contact force, so a control step costs microseconds. At ``on_end`` it turns
the episode into rerun chunks (:mod:`writer`, :mod:`world3d`, :mod:`mujoco_scene`,
:mod:`text`), writes them with ``rerun.chunk.ChunkStore.write_rrd`` into ``<path>.tmp``
in the calling thread (no global recording, no sink threads), then renames the file
into place, so a reader never sees half a recording. With ``embed_layout=True`` it
writes through a dedicated ``rr.RecordingStream`` file sink instead, which embeds the
default blueprint (:mod:`blueprint`). The entity tree is in docs/recording.md.
"""

from __future__ import annotations

import gc
import os
import uuid
from pathlib import Path
from typing import Any

import rerun as rr
from rerun.chunk import ChunkStore

from saatt_mj.errors import RecordingError
from saatt_mj.params import Params
from saatt_mj.recording.blueprint import default_blueprint, save_layout
from saatt_mj.recording.entities import APP_ID, episode_name
from saatt_mj.recording.mujoco_scene import RecordedScene
from saatt_mj.recording.writer import ChunkSink, Writer
from saatt_mj.types import Decision, Layout, Observation, World


class EpisodeRecorder:
    """Records one episode to ``path`` (``.rrd``); an ``EpisodeObserver``.

    Args:
        path: the recording to write, normally ``DIR/recordings/<scenario>_<method>_<seed>.rrd``.
        backend: "2d" or "mujoco" (only used for the recording's name and properties).
        params: the run's parameters (radii and bubble margins); defaults to ``Params()``.
        write_layout: also write ``layout.rbl`` beside the recording if it is missing.
        embed_layout: also embed the layout in the ``.rrd`` as its default blueprint, so
            that plain ``rerun FILE.rrd`` shows it. Off by default: it costs about as much
            as the rest of the recording, and ``python -m saatt_mj.view`` always opens a
            recording together with its run's ``layout.rbl``.
    """

    def __init__(
        self,
        path: str | Path,
        backend: str,
        params: Params | None = None,
        *,
        write_layout: bool = True,
        embed_layout: bool = False,
    ) -> None:
        self.path = Path(path)
        self.backend = backend
        self.params = params or Params()
        self.write_layout = write_layout
        self.embed_layout = embed_layout
        self._layout: Layout | None = None
        self._obs: list[Observation] = []
        self._decisions: list[Decision] = []
        self._scene: RecordedScene | None = None
        self.written: Path | None = None

    # -- observer protocol -----------------------------------------------------------
    def on_reset(self, layout: Layout, obs: Observation, world: World) -> None:
        self._layout = layout
        self._obs = [obs]
        self._decisions = []
        self.written = None
        scene = world.scene()
        self._scene = RecordedScene(scene) if scene is not None else None
        if self._scene is not None:
            self._scene.sample(world)

    def on_step(self, obs: Observation, decision: Decision, world: World) -> None:
        self._obs.append(obs)
        self._decisions.append(decision)
        if self._scene is not None:
            self._scene.sample(world)

    def on_end(self, result: Any) -> None:
        self.write(result)

    def close(self) -> None:
        """Nothing stays open between episodes; kept for symmetry with other observers."""

    # -- writing ---------------------------------------------------------------------------
    def write(self, result: Any = None) -> Path:
        """Write the recorded episode to ``self.path`` and return it."""
        if self._layout is None:
            raise RecordingError(f"nothing to write to {self.path}: on_reset was never called")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.write_layout:
            save_layout(self.path.parent, self._layout.room_width_m, self._layout.room_height_m)
        tmp = self.path.with_name(self.path.name + ".tmp")
        layout = self._layout
        stem = episode_name(layout.scenario, self._method_name(result), layout.seed)
        name = f"{stem} ({self.backend})"
        # Building the chunks allocates many small objects; a cyclic-GC pass over the
        # episode's (and the run's) live objects in the middle of it would cost more than
        # the recording itself, so collection waits until we are done.
        gc_was_enabled = gc.isenabled()
        gc.disable()
        try:
            if self.embed_layout:
                self._write_with_stream(tmp, name, result)
            else:
                self._write_with_chunks(tmp, name, result)
        except Exception as exc:
            if tmp.exists():
                tmp.unlink()
            raise RecordingError(f"could not write recording {self.path}: {exc}") from exc
        finally:
            if gc_was_enabled:
                gc.enable()
        os.replace(tmp, self.path)
        self.written = self.path
        return self.path

    def _writer(self, sink: Any, result: Any) -> Writer:
        assert self._layout is not None
        return Writer(
            sink,
            self._layout,
            self._obs,
            self._decisions,
            self._scene,
            self.params,
            self.backend,
            result,
        )

    def _write_with_chunks(self, tmp: Path, name: str, result: Any) -> None:
        """Build the chunks in this thread and write them in one go (no sink threads:
        robust to a busy machine, and the file is complete when this returns)."""
        sink = ChunkSink()
        self._writer(sink, result).write_all()
        sink.send_recording_name(name)
        ChunkStore.from_chunks(sink.chunks).write_rrd(
            tmp, application_id=APP_ID, recording_id=str(uuid.uuid4())
        )

    def _write_with_stream(self, tmp: Path, name: str, result: Any) -> None:
        """A dedicated ``RecordingStream`` with a file sink, so that the layout can be
        embedded as the recording's default blueprint."""
        assert self._layout is not None
        layout = self._layout
        # No batching: every send_columns already is one chunk.
        stream = rr.RecordingStream(
            APP_ID, recording_id=uuid.uuid4(), batcher_config=rr.ChunkBatcherConfig.NEVER()
        )
        try:
            blueprint = default_blueprint(float(layout.room_width_m), float(layout.room_height_m))
            stream.save(str(tmp), default_blueprint=blueprint)
            stream.send_recording_name(name)
            self._writer(stream, result).write_all()
        finally:
            stream.disconnect()  # flushes and closes the file sink (writes the footer)

    def _method_name(self, result: Any) -> str:
        if result is not None and getattr(result, "method", None):
            return str(result.method)
        if self._decisions:
            return self._decisions[0].method
        return "unknown"
