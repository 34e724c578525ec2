"""Turns a buffered episode into rerun chunks: the writer core, properties and series.

:class:`Writer` holds the episode (observations, decisions, the world's recorded scene)
and sends columns to a sink (a :class:`ChunkSink`, or a ``RecordingStream`` when the
layout is embedded); :mod:`world3d` draws the 3D scene, :mod:`text` the decisions.
One ``send_columns`` per entity where possible: per-call overhead, not data volume,
dominates the cost.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import rerun as rr
from rerun.chunk import Chunk

from saatt_mj.errors import RecordingError
from saatt_mj.params import Params
from saatt_mj.recording.entities import time_index
from saatt_mj.recording.mujoco_scene import RecordedScene
from saatt_mj.types import Decision, Layout, Observation

_STATIC_CHUNKS: dict[tuple, Chunk] = {}
_STATIC_CACHE_MAX = 512


class ChunkSink:
    """Collects what a ``RecordingStream`` would send (static logs, columns, properties)
    as :class:`rerun.chunk.Chunk` objects."""

    def __init__(self) -> None:
        self.chunks: list[Chunk] = []

    def log(self, entity: str, *archetypes: Any, static: bool = False) -> None:
        if not static:
            raise RecordingError(
                "ChunkSink only takes static logs; use send_columns for temporal data"
            )
        columns = []
        for arch in archetypes:
            for batch in arch.as_component_batches():
                columns.append(batch.partition([len(batch.as_arrow_array())]))
        self.chunks.append(Chunk.from_columns(entity, [], columns))

    def static_cached(self, key: tuple, entity: str, build: Any, log: Any = None) -> bool:
        """Append the cached static chunk for ``key``, building it on first use."""
        chunk = _STATIC_CHUNKS.get(key)
        if chunk is None:
            n = len(self.chunks)
            if log is not None:
                log()
            else:
                self.log(entity, *build(), static=True)
            if len(self.chunks) != n + 1:
                return True  # built more than one chunk: keep them, do not cache
            if len(_STATIC_CHUNKS) >= _STATIC_CACHE_MAX:
                _STATIC_CHUNKS.clear()
            _STATIC_CHUNKS[key] = self.chunks[-1]
            return True
        self.chunks.append(chunk)
        return True

    def send_columns(self, entity: str, indexes: Any, columns: Any) -> None:
        self.chunks.append(Chunk.from_columns(entity, indexes, columns))

    def send_property(self, name: str, values: Any) -> None:
        self.chunks.append(Chunk.from_property(name, values))

    def send_recording_name(self, name: str) -> None:
        self.chunks.append(
            Chunk.from_columns(
                "/__properties", [], rr.archetypes.RecordingInfo.columns(name=[name])
            )
        )


class Writer:
    """Turns the buffered episode into rerun columns on one stream (one call per entity
    where possible: per-call overhead, not data volume, dominates the cost)."""

    def __init__(
        self,
        stream: rr.RecordingStream,
        layout: Layout,
        obs: list[Observation],
        decisions: list[Decision],
        scene: RecordedScene | None,
        params: Params,
        backend: str,
        result: Any,
    ) -> None:
        self.s = stream
        self.layout = layout
        self.obs = obs
        self.decisions = decisions
        self.scene = scene
        self.params = params
        self.backend = backend
        self.result = result
        self.steps = np.array([o.step for o in obs], np.int64)
        self.times = np.array([o.t_s for o in obs], float)
        # decision i was taken at observation i (before the step it commands)
        n = len(decisions)
        self.d_steps = self.steps[:n]
        self.d_times = self.times[:n]
        self.wc = np.array([[o.wheelchair.x, o.wheelchair.y, o.wheelchair.theta] for o in obs])
        # time columns shared by every entity logged once per observation / per decision
        self._obs_index = time_index(self.steps, self.times) if len(self.steps) else None
        self._decision_index = time_index(self.d_steps, self.d_times) if n else None
        # pedestrians (T, N, 2) in the layout's id order and radii (N,): set by world3d.bodies
        self.ped_xy: np.ndarray | None = None
        self.ped_radius: np.ndarray | None = None

    # -- helpers ---------------------------------------------------------------------------
    def send(
        self,
        entity: str,
        columns: Any,
        steps: np.ndarray | None = None,
        times: np.ndarray | None = None,
    ) -> None:
        if steps is None:
            indexes = self._obs_index
        elif steps is self.d_steps:
            indexes = self._decision_index
        else:
            if len(steps) == 0:
                return
            indexes = time_index(steps, times if times is not None else self.times)
        if indexes is None:
            return
        self.s.send_columns(entity, indexes=indexes, columns=columns)

    def at(self, rows: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """Steps and times of the decisions ``rows`` (the shared index when it is all of them)."""
        if len(rows) == len(self.decisions):
            return self.d_steps, self.d_times
        return self.d_steps[rows], self.d_times[rows]

    def static(self, entity: str, archetype: Any, *extra: Any) -> None:
        self.s.log(entity, archetype, *extra, static=True)

    def static_cached(self, key: tuple, entity: str, build: Any, log: Any = None) -> None:
        """Static data that is the same in many episodes (room, body shapes, styles):
        with the chunk sink its chunk is built once per process and reused."""
        cached = getattr(self.s, "static_cached", None)
        if cached is not None and cached((entity, *key), entity, build, log):
            return
        if log is not None:
            log()
        else:
            self.static(entity, *build())

    # -- everything ------------------------------------------------------------------------
    def write_all(self) -> None:
        """Everything, in the order the viewer's entity tree lists it."""
        from saatt_mj.recording import text, world3d

        self._properties()
        world3d.static_scene(self)
        world3d.bodies(self)
        world3d.trail_and_waypoint(self)
        world3d.plan(self)
        text.decision_text(self)
        series(self)

    def _properties(self) -> None:
        info: dict[str, Any] = {
            "scenario": self.layout.scenario,
            "seed": str(self.layout.seed),
            "backend": self.backend,
            "room_m": f"{self.layout.room_width_m:g}x{self.layout.room_height_m:g}",
            "steps": str(len(self.decisions)),
        }
        if self.result is not None:
            info["method"] = str(getattr(self.result, "method", ""))
            metrics = getattr(self.result, "metrics", {}) or {}
            info["metrics"] = json.dumps({k: float(v) for k, v in metrics.items()})
            info["failure_reason"] = str(getattr(self.result, "failure_reason", ""))
        self.s.send_property("episode", rr.AnyValues(**info))


def series(w: Writer) -> None:
    """Scalars: v, omega, jerk, v_ref, clearance, contact force, LLM latency."""
    # Series names and colours come from the entity names and the viewer's defaults:
    # one static styling message per series would cost more than the series itw.
    env = w.params.env
    v = np.array([o.wheelchair.v for o in w.obs])
    w.send("series/v", rr.Scalars.columns(scalars=v))
    w.send(
        "series/omega",
        rr.Scalars.columns(scalars=np.array([o.wheelchair.omega for o in w.obs])),
    )
    if len(v) >= 3:
        jerk = (v[2:] - 2 * v[1:-1] + v[:-2]) / env.dt_s**2
        w.send("series/jerk", rr.Scalars.columns(scalars=jerk), w.steps[2:], w.times[2:])
    if w.decisions:
        w.send(
            "series/v_ref",
            rr.Scalars.columns(scalars=np.array([d.v_ref for d in w.decisions], float)),
            w.d_steps,
            w.d_times,
        )
    if any(o.pedestrians for o in w.obs):
        ped_xy = w.ped_xy
        if ped_xy is not None and ped_xy.shape[1]:
            dist = (
                np.linalg.norm(ped_xy - w.wc[:, None, :2], axis=2)
                - env.r_wc_m
                - w.ped_radius[None, :]
            )
            with np.errstate(all="ignore"):
                clr = np.where(
                    np.isnan(dist).all(axis=1),
                    np.nan,
                    np.nanmin(np.where(np.isnan(dist), np.inf, dist), axis=1),
                )
        else:
            clr = np.array(
                [
                    min(
                        (
                            math.hypot(p.x - o.wheelchair.x, p.y - o.wheelchair.y)
                            - env.r_wc_m
                            - p.radius_m
                            for p in o.pedestrians
                        ),
                        default=math.nan,
                    )
                    for o in w.obs
                ]
            )
        w.send("series/clearance", rr.Scalars.columns(scalars=clr))
    if w.scene is not None and w.scene.contact:
        w.send("series/contact_force", rr.Scalars.columns(scalars=np.array(w.scene.contact, float)))
    lat_idx, lat = [], []
    for i, d in enumerate(w.decisions):
        if d.llm_called and d.llm_record:
            value = d.llm_record.get("latency_s")
            if isinstance(value, (int, float)) and math.isfinite(float(value)):
                lat_idx.append(i)
                lat.append(float(value))
    if lat_idx:
        w.send(
            "series/llm_latency",
            rr.Scalars.columns(scalars=lat),
            w.d_steps[lat_idx],
            w.d_times[lat_idx],
        )
        w.static_cached(
            ("points",),
            "series/llm_latency",
            lambda: [
                rr.SeriesPoints(
                    markers=["circle"], marker_sizes=[4.0], colors=[(250, 200, 60, 255)]
                )
            ],
        )
