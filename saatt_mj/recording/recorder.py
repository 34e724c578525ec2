"""The one module that writes rerun recordings (``.rrd``) and the default layout (``.rbl``).

An :class:`EpisodeRecorder` is an ``EpisodeObserver``: during the episode it only keeps
references to the observations and decisions (and, on the MuJoCo world, copies of the
tracked bodies' poses and the contact force), so a control step costs microseconds.
At ``on_end`` it turns the whole episode into rerun chunks (one per entity and
archetype batch, built with the same ``*.columns`` API as ``send_columns``) and writes
them with ``rerun.chunk.ChunkStore.write_rrd`` into ``<path>.tmp`` in the calling thread
(no global recording, no sink threads), then renames the file into place, so a reader
never sees half a recording. With ``embed_layout=True`` it writes through a dedicated
``rr.RecordingStream`` file sink instead, which embeds the default blueprint.

Entity tree (see docs/recording.md):

* ``world/...``   3D scene, metres, z up: room, goal, true bubble(s), wheelchair and
  pedestrians (poses per step; shapes from MJCF geoms on MuJoCo, cylinders/capsules on
  2D), trail, waypoint, plan (``path``, ``force``, ``detour``, ``bubbles``).
* ``decisions/...`` text: ``rationale`` (every decision's rationale, in order),
  ``chosen`` (SAATT's chosen hypothesis each step), ``hypotheses`` (all k scored
  hypotheses at each LLM call), ``hypothesis_table`` (a markdown document per LLM call:
  the scored hypotheses and the call's record).
* ``series/...``  scalars: v, v_ref, omega, jerk, clearance, contact_force, llm_latency.
"""

from __future__ import annotations

import functools
import gc
import json
import math
import os
import uuid
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from rerun.chunk import Chunk, ChunkStore

from saatt_mj.errors import RecordingError
from saatt_mj.metrics import bubble_of_group
from saatt_mj.params import Params
from saatt_mj.types import Decision, Hypothesis, Layout, Observation

APP_ID = "saatt_mj"
LAYOUT_FILE = "layout.rbl"
RECORDINGS_DIR = "recordings"
TIMELINES: tuple[str, str] = ("step", "sim_time")

WHEELCHAIR = "world/wheelchair"
PEDESTRIANS = "world/pedestrians"
RATIONALE = "decisions/rationale"
CHOSEN = "decisions/chosen"
HYPOTHESES = "decisions/hypotheses"
HYPOTHESIS_TABLE = "decisions/hypothesis_table"
SERIES = (
    "series/v",
    "series/v_ref",
    "series/omega",
    "series/jerk",
    "series/clearance",
    "series/contact_force",
    "series/llm_latency",
)

_TRAIL_MAX_POINTS = 200
_WC_HEIGHT_M = 1.0
_PED_HEIGHT_M = 1.7

# Colours (RGBA).
_C_WC = (40, 110, 230, 255)
_C_PED = (240, 140, 40, 255)
_C_INTENT = {
    "yield": (60, 180, 90, 255),
    "rush": (220, 50, 50, 255),
    "constant_velocity": (240, 140, 40, 255),
}
_C_GOAL = (40, 200, 90, 160)
_C_TRUE_BUBBLE = (40, 200, 90, 200)
_C_DET_BUBBLE = (220, 60, 200, 220)
_C_PATH = (0, 200, 220, 255)
_C_FORCE = (240, 210, 0, 255)
_C_DETOUR = (220, 60, 200, 255)
_C_WAYPOINT = (250, 250, 250, 255)
_C_TRAIL = (90, 150, 250, 255)
_C_WALL = (150, 150, 160, 255)
_C_FLOOR = (60, 60, 66, 255)


def episode_name(scenario: str, method: str, seed: int) -> str:
    """``<scenario>_<method>_<seed>``, the stem of an episode's files."""
    return f"{scenario}_{method}_{seed}"


def recording_path(run_dir: str | Path, scenario: str, method: str, seed: int) -> Path:
    """``DIR/recordings/<scenario>_<method>_<seed>.rrd``."""
    return Path(run_dir) / RECORDINGS_DIR / f"{episode_name(scenario, method, seed)}.rrd"


# --------------------------------------------------------------------------- blueprint
@functools.lru_cache(maxsize=8)
def default_blueprint(room_width_m: float = 10.0, room_height_m: float = 10.0) -> rrb.Blueprint:
    """The default layout.

    Top row: "Top-down" (the 3D scene seen from straight above the room centre, +x right,
    +y up) and "3D" (an oblique orbit view). Bottom row: the "Decisions" text log (every
    rationale, SAATT's chosen hypothesis each step, all k scored hypotheses at each LLM
    call), a tab pair "Hypotheses (last LLM call)" / "LLM record", and a 2-column grid of
    time series. The time panel is open on the ``step`` timeline.
    """
    W, H = float(room_width_m), float(room_height_m)
    centre = (W / 2, H / 2, 0.0)
    height = 0.85 * max(W, H) + 2.0
    series_views = [
        rrb.TimeSeriesView(
            name="Speed v, v_ref (m/s)", origin="/series", contents=["/series/v", "/series/v_ref"]
        ),
        rrb.TimeSeriesView(
            name="Yaw rate omega (rad/s)", origin="/series", contents=["/series/omega"]
        ),
        rrb.TimeSeriesView(name="Jerk (m/s³)", origin="/series", contents=["/series/jerk"]),
        rrb.TimeSeriesView(
            name="Clearance to nearest pedestrian (m)",
            origin="/series",
            contents=["/series/clearance"],
        ),
        rrb.TimeSeriesView(
            name="Contact force (N, MuJoCo)", origin="/series", contents=["/series/contact_force"]
        ),
        rrb.TimeSeriesView(
            name="LLM latency (s)", origin="/series", contents=["/series/llm_latency"]
        ),
    ]
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                rrb.Spatial3DView(
                    name="Top-down",
                    origin="/world",
                    eye_controls=rrb.EyeControls3D(
                        kind=rrb.Eye3DKind.Orbital,
                        # straight down, with +y as the eye's up: +x right, +y up on screen
                        position=(W / 2, H / 2, height),
                        look_target=centre,
                        eye_up=(0.0, 1.0, 0.0),
                    ),
                    line_grid=rrb.LineGrid3D(visible=True, spacing=1.0),
                ),
                rrb.Spatial3DView(
                    name="3D",
                    origin="/world",
                    eye_controls=rrb.EyeControls3D(
                        kind=rrb.Eye3DKind.Orbital,
                        position=(W / 2, -0.45 * H, 0.6 * max(W, H)),
                        look_target=centre,
                        eye_up=(0.0, 0.0, 1.0),
                    ),
                ),
                column_shares=[1, 1],
            ),
            rrb.Horizontal(
                rrb.TextLogView(name="Decisions", origin="/decisions"),
                rrb.TextDocumentView(
                    name="Hypotheses and LLM record (last call)", origin=f"/{HYPOTHESIS_TABLE}"
                ),
                rrb.Grid(*series_views, grid_columns=2),
                column_shares=[2, 1, 2],
            ),
            row_shares=[3, 2],
        ),
        rrb.TimePanel(timeline="step", state="expanded"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        collapse_panels=False,
    )


def save_layout(
    directory: str | Path,
    room_width_m: float = 10.0,
    room_height_m: float = 10.0,
    overwrite: bool = False,
) -> Path:
    """Write the default layout to ``directory/layout.rbl`` (atomically) and return it."""
    directory = Path(directory)
    target = directory / LAYOUT_FILE
    if target.exists() and not overwrite:
        return target
    directory.mkdir(parents=True, exist_ok=True)
    tmp = directory / f".layout-{os.getpid()}-{uuid.uuid4().hex[:8]}.rbl"
    try:
        default_blueprint(float(room_width_m), float(room_height_m)).save(APP_ID, str(tmp))
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            tmp.unlink()
    return target


# ------------------------------------------------------------------------------ math
def _yaw_quat(yaw: np.ndarray) -> np.ndarray:
    """Quaternions (x, y, z, w) of rotations about z by ``yaw`` (rad), shape (T, 4)."""
    yaw = np.asarray(yaw, float)
    q = np.zeros((len(yaw), 4))
    q[:, 2] = np.sin(yaw / 2.0)
    q[:, 3] = np.cos(yaw / 2.0)
    return q


def _quat_conj_wxyz(q: np.ndarray) -> np.ndarray:
    out = q.copy()
    out[..., 1:] *= -1.0
    return out


def _quat_mul_wxyz(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def _quat_rotate_wxyz(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v`` (..., 3) by unit quaternions ``q`` (..., 4, w first)."""
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def _wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def _mat_to_quat_wxyz(mat9: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(mat9, float).reshape(9))
    return q


# ------------------------------------------------------------------- MuJoCo geometry
@dataclass
class _GeomSpec:
    """A static shape: the entity of its body, its pose in the body frame, kind, sizes."""

    entity: str
    translation: tuple[float, float, float]
    quat_xyzw: tuple[float, float, float, float]
    kind: str  # box | sphere | ellipsoid | capsule | cylinder | mesh
    size: tuple[float, ...]
    color: tuple[int, int, int, int]
    mesh: tuple[np.ndarray, np.ndarray] | None = None
    gid: int = -1

    def key(self) -> tuple:
        return (
            self.translation,
            self.quat_xyzw,
            self.kind,
            self.size,
            self.color,
            self.gid if self.mesh is not None else -1,
        )


@dataclass
class _TrackedBody:
    """An entity driven by a MuJoCo subtree: root body id and the other bodies in it."""

    entity: str
    root: int
    children: list[tuple[int, str]] = field(default_factory=list)  # (body id, entity path)
    geoms: list[_GeomSpec] = field(default_factory=list)


_MJ_ATTR_CHAINS: tuple[tuple[str, ...], ...] = (
    (),
    ("physics",),
    ("_physics",),
    ("env", "physics"),
    ("_env", "physics"),
    ("task", "physics"),
    ("sim",),
)


_CONTACT_ATTRS: tuple[tuple[str | None, str], ...] = (
    (None, "contact_force_n"),
    (None, "step_peak_force_n"),
    ("task", "step_peak_force_n"),
)


def find_mujoco(world: Any) -> tuple[Any, Any] | None:
    """The world's ``(mujoco.MjModel, mujoco.MjData)``, or None for a non-MuJoCo world.

    Looks for ``model``/``data`` (raw or dm_control wrappers with ``.ptr``) on the world
    and on ``world.physics``, ``world._physics``, ``world.env.physics``...
    """
    try:
        import mujoco
    except ImportError:  # pragma: no cover - mujoco is a dependency
        return None
    for chain in _MJ_ATTR_CHAINS:
        obj = world
        for attr in chain:
            try:
                obj = getattr(obj, attr, None)
            except Exception:  # noqa: BLE001 - a property may refuse before reset
                obj = None
            if obj is None:
                break
        if obj is None:
            continue
        model = getattr(obj, "model", None)
        data = getattr(obj, "data", None)
        model = getattr(model, "ptr", model)
        data = getattr(data, "ptr", data)
        if isinstance(model, mujoco.MjModel) and isinstance(data, mujoco.MjData):
            return model, data
    return None


def _name(model: Any, objtype: Any, idx: int, fallback: str, short: bool = False) -> str:
    """An entity-path part for a MuJoCo element; ``short`` drops a composer prefix
    (``wheelchair/seat`` -> ``seat``)."""
    import mujoco

    name = mujoco.mj_id2name(model, objtype, idx) or ""
    if short:
        name = name.rsplit("/", 1)[-1]
    return rr.escape_entity_path_part(name) if name else fallback


def _geom_rgba(model: Any, g: int) -> tuple[int, int, int, int]:
    rgba = model.geom_rgba[g]
    matid = int(model.geom_matid[g])
    if matid >= 0:
        rgba = model.mat_rgba[matid]
    return tuple(int(round(float(c) * 255)) for c in np.clip(rgba, 0.0, 1.0))  # type: ignore[return-value]


def _geom_spec(
    model: Any, g: int, entity: str, pos: np.ndarray, quat_wxyz: np.ndarray
) -> _GeomSpec | None:
    import mujoco

    t = int(model.geom_type[g])
    size = tuple(float(s) for s in model.geom_size[g])
    kinds = {
        int(mujoco.mjtGeom.mjGEOM_BOX): "box",
        int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
        int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid",
        int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
        int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
        int(mujoco.mjtGeom.mjGEOM_MESH): "mesh",
    }
    kind = kinds.get(t)
    if kind is None:  # planes, height fields, SDFs: not drawn
        return None
    mesh = None
    if kind == "mesh":
        mid = int(model.geom_dataid[g])
        if mid < 0:
            return None
        va, vn = int(model.mesh_vertadr[mid]), int(model.mesh_vertnum[mid])
        fa, fn = int(model.mesh_faceadr[mid]), int(model.mesh_facenum[mid])
        mesh = (
            np.array(model.mesh_vert[va : va + vn], np.float32),
            np.array(model.mesh_face[fa : fa + fn], np.uint32),
        )
    q = np.asarray(quat_wxyz, float)
    return _GeomSpec(
        entity=entity,
        translation=tuple(float(v) for v in pos),  # type: ignore[arg-type]
        quat_xyzw=(float(q[1]), float(q[2]), float(q[3]), float(q[0])),
        kind=kind,
        size=size,
        color=_geom_rgba(model, g),
        mesh=mesh,
        gid=g,
    )


def _subtree(model: Any, body: int) -> set[int]:
    """``body`` and all its descendants (MuJoCo numbers children after their parents)."""
    out = {body}
    for b in range(body + 1, model.nbody):
        if int(model.body_parentid[b]) in out:
            out.add(b)
    return out


def _visible_geoms(model: Any, body_ids: set[int]) -> list[int]:
    """Geoms of ``body_ids`` in the groups MuJoCo's viewer shows (0-2), else all of them."""
    geoms = [g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in body_ids]
    shown = [g for g in geoms if int(model.geom_group[g]) <= 2]
    return shown or geoms


class _MujocoTracker:
    """Matches the world's MuJoCo bodies to the wheelchair and pedestrians and records them."""

    def __init__(self, model: Any, data: Any, obs: Observation) -> None:
        import mujoco

        self.model, self.data = model, data
        parent = [int(model.body_parentid[b]) for b in range(model.nbody)]
        depth = [0] * model.nbody
        for b in range(1, model.nbody):
            depth[b] = depth[parent[b]] + 1
        names = {
            b: (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or "").lower()
            for b in range(model.nbody)
        }
        claimed: set[int] = {0}

        def pick(xy: np.ndarray, prefer: str, tol: float) -> int | None:
            # the shallowest unclaimed body at the observed position (a composer
            # attachment frame, or the moving body below a static one), by name if possible
            cands = []
            for b in range(1, model.nbody):
                dist = float(np.linalg.norm(data.xpos[b, :2] - xy))
                if b not in claimed and dist <= tol:
                    cands.append((prefer not in names[b], depth[b], dist, b))
            if not cands:
                return None
            chosen = min(cands)[3]
            claimed.update(_subtree(model, chosen))
            return chosen

        self.bodies: dict[str, _TrackedBody] = {}
        wc = pick(obs.wheelchair.xy, "wheelchair", 0.5)
        if wc is not None:
            self.bodies[WHEELCHAIR] = self._track(WHEELCHAIR, wc)
        for p in obs.pedestrians:
            b = pick(p.xy, "ped", 0.5)
            if b is not None:
                ent = f"{PEDESTRIANS}/p{p.id}"
                self.bodies[ent] = self._track(ent, b)
        tracked_bodies: set[int] = set()
        for tb in self.bodies.values():
            tracked_bodies.update(_subtree(model, tb.root))
        self.wc_geoms: np.ndarray = np.zeros(model.ngeom, bool)
        if wc is not None:
            wc_bodies = _subtree(model, wc)
            self.wc_geoms[
                [g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in wc_bodies]
            ] = True
        plane = int(mujoco.mjtGeom.mjGEOM_PLANE)
        self.ignored_geoms = np.array([int(t) == plane for t in model.geom_type], bool)
        # Static scenery: every geom of an untracked body, at its pose now.
        static_bodies = set(range(model.nbody)) - tracked_bodies
        self.static_geoms: list[_GeomSpec] = []
        for g in _visible_geoms(model, static_bodies):
            spec = _geom_spec(
                model, g, "world/room/mjcf", data.geom_xpos[g], _mat_to_quat_wxyz(data.geom_xmat[g])
            )
            if spec is not None:
                self.static_geoms.append(spec)
        ids = [tb.root for tb in self.bodies.values()]
        for tb in self.bodies.values():
            ids.extend(b for b, _ in tb.children)
        self.ids = np.array(ids, int)
        self.xpos: list[np.ndarray] = []
        self.xquat: list[np.ndarray] = []
        self.contact: list[float] = []
        self._force_source: tuple[str | None, str] | None = None
        self._force_probed = False

    def _track(self, entity: str, root: int) -> _TrackedBody:
        import mujoco

        m = self.model
        tb = _TrackedBody(entity=entity, root=root)
        for b in sorted(_subtree(m, root)):
            if b == root:
                parent = f"{entity}/mjcf"
            else:
                parent = f"{entity}/mjcf/{_name(m, mujoco.mjtObj.mjOBJ_BODY, b, f'body{b}', short=True)}_{b}"
                tb.children.append((b, parent))
            for g in _visible_geoms(m, {b}):
                spec = _geom_spec(m, g, parent, m.geom_pos[g], m.geom_quat[g])
                if spec is not None:
                    tb.geoms.append(spec)
        return tb

    def sample(self, world: Any) -> None:
        """Copy the tracked poses and the wheelchair's contact force for this step."""
        self.xpos.append(self.data.xpos[self.ids])  # fancy indexing copies
        self.xquat.append(self.data.xquat[self.ids])
        self.contact.append(self._contact_force(world))

    def _contact_force(self, world: Any) -> float:
        """The world's own per-step contact force if it has one (MujocoWorld:
        ``task.step_peak_force_n``, the peak wheelchair-pedestrian normal force during the
        step), else the summed normal force of the wheelchair's non-floor contacts now."""
        if self._force_source is not None:
            owner, attr = self._force_source
            try:
                obj = world if owner is None else getattr(world, owner)
                value = getattr(obj, attr)
                return float(value() if callable(value) else value)
            except Exception:  # noqa: BLE001 - fall back to our own measurement
                self._force_source = None
        if self._force_source is None and not self._force_probed:
            self._force_probed = True
            for owner, attr in _CONTACT_ATTRS:
                try:
                    obj = world if owner is None else getattr(world, owner, None)
                    value = getattr(obj, attr, None) if obj is not None else None
                    if value is not None:
                        self._force_source = (owner, attr)
                        return float(value() if callable(value) else value)
                except Exception:  # noqa: BLE001
                    continue
        import mujoco

        d = self.data
        n = int(d.ncon)
        if n == 0 or not self.wc_geoms.any():
            return 0.0
        g1 = np.asarray(d.contact.geom1[:n], int)
        g2 = np.asarray(d.contact.geom2[:n], int)
        wc1, wc2 = self.wc_geoms[g1], self.wc_geoms[g2]
        other = np.where(wc1, g2, g1)
        sel = np.nonzero((wc1 ^ wc2) & ~self.ignored_geoms[other])[0]
        total = 0.0
        f6 = np.zeros(6)
        for i in sel:
            mujoco.mj_contactForce(self.model, d, int(i), f6)
            total += abs(float(f6[0]))
        return total

    def poses(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """entity -> (translations (T, 3), quaternions xyzw (T, 4)); children relative to root."""
        xpos = np.stack(self.xpos)  # (T, n, 3)
        xquat = np.stack(self.xquat)  # (T, n, 4) wxyz
        col = {int(b): i for i, b in enumerate(self.ids)}
        out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for tb in self.bodies.values():
            rp, rq = xpos[:, col[tb.root]], xquat[:, col[tb.root]]
            out[tb.entity] = (rp, _wxyz_to_xyzw(rq))
            inv = _quat_conj_wxyz(rq)
            for b, ent in tb.children:
                p = _quat_rotate_wxyz(inv, xpos[:, col[b]] - rp)
                q = _quat_mul_wxyz(inv, xquat[:, col[b]])
                out[ent] = (p, _wxyz_to_xyzw(q))
        return out


# ----------------------------------------------------------------------------- recorder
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
        self._mj: _MujocoTracker | None = None
        self.written: Path | None = None

    # -- observer protocol -----------------------------------------------------------
    def on_reset(self, layout: Layout, obs: Observation, world: Any) -> None:
        self._layout = layout
        self._obs = [obs]
        self._decisions = []
        self.written = None
        self._mj = None
        handles = find_mujoco(world)
        if handles is not None:
            self._mj = _MujocoTracker(handles[0], handles[1], obs)
            self._mj.sample(world)

    def on_step(self, obs: Observation, decision: Decision, world: Any) -> None:
        self._obs.append(obs)
        self._decisions.append(decision)
        if self._mj is not None:
            self._mj.sample(world)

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
        name = f"{episode_name(layout.scenario, self._method_name(result), layout.seed)} ({self.backend})"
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

    def _writer(self, sink: Any, result: Any) -> _Writer:
        assert self._layout is not None
        return _Writer(
            sink,
            self._layout,
            self._obs,
            self._decisions,
            self._mj,
            self.params,
            self.backend,
            result,
        )

    def _write_with_chunks(self, tmp: Path, name: str, result: Any) -> None:
        """Build the chunks in this thread and write them in one go (no sink threads:
        robust to a busy machine, and the file is complete when this returns)."""
        sink = _ChunkSink()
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


_STATIC_CHUNKS: dict[tuple, Chunk] = {}
_STATIC_CACHE_MAX = 512


class _ChunkSink:
    """Collects what a ``RecordingStream`` would send (static logs, columns, properties)
    as :class:`rerun.chunk.Chunk` objects."""

    def __init__(self) -> None:
        self.chunks: list[Chunk] = []

    def log(self, entity: str, *archetypes: Any, static: bool = False) -> None:
        if not static:
            raise RecordingError(
                "_ChunkSink only takes static logs; use send_columns for temporal data"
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


class _Writer:
    """Turns the buffered episode into rerun columns on one stream (one call per entity
    where possible: per-call overhead, not data volume, dominates the cost)."""

    def __init__(
        self,
        stream: rr.RecordingStream,
        layout: Layout,
        obs: list[Observation],
        decisions: list[Decision],
        mj: _MujocoTracker | None,
        params: Params,
        backend: str,
        result: Any,
    ) -> None:
        self.s = stream
        self.layout = layout
        self.obs = obs
        self.decisions = decisions
        self.mj = mj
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
        self._obs_index = _index(self.steps, self.times) if len(self.steps) else None
        self._decision_index = _index(self.d_steps, self.d_times) if n else None

    # -- helpers ---------------------------------------------------------------------------
    def _send(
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
            indexes = _index(steps, times if times is not None else self.times)
        if indexes is None:
            return
        self.s.send_columns(entity, indexes=indexes, columns=columns)

    def _at(self, rows: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """Steps and times of the decisions ``rows`` (the shared index when it is all of them)."""
        if len(rows) == len(self.decisions):
            return self.d_steps, self.d_times
        return self.d_steps[rows], self.d_times[rows]

    def _static(self, entity: str, archetype: Any, *extra: Any) -> None:
        self.s.log(entity, archetype, *extra, static=True)

    def _static_cached(self, key: tuple, entity: str, build: Any, log: Any = None) -> None:
        """Static data that is the same in many episodes (room, body shapes, styles):
        with the chunk sink its chunk is built once per process and reused."""
        cached = getattr(self.s, "static_cached", None)
        if cached is not None and cached((entity, *key), entity, build, log):
            return
        if log is not None:
            log()
        else:
            self._static(entity, *build())

    # -- everything ------------------------------------------------------------------------
    def write_all(self) -> None:
        self._properties()
        self._static_scene()
        self._bodies()
        self._trail_and_waypoint()
        self._plan()
        self._decision_text()
        self._series()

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

    # -- static ------------------------------------------------------------------------------
    def _static_scene(self) -> None:
        lay, env, planner = self.layout, self.params.env, self.params.planner
        W, H = float(lay.room_width_m), float(lay.room_height_m)
        self._static_cached(("vc",), "world", lambda: [rr.ViewCoordinates.RIGHT_HAND_Z_UP])
        floor = ([W / 2, H / 2, -0.01], [W / 2, H / 2, 0.01])
        if self.mj is not None and self.mj.static_geoms:
            self._geoms("world/room/mjcf", self.mj.static_geoms)
            self._static_cached(
                ("room-mjcf", W, H),
                "world/room",
                lambda: [
                    rr.Boxes3D(
                        centers=[floor[0]],
                        half_sizes=[floor[1]],
                        colors=[_C_FLOOR],
                        fill_mode="solid",
                    ),
                    rr.LineStrips3D(
                        [[[0, 0, 0.01], [W, 0, 0.01], [W, H, 0.01], [0, H, 0.01], [0, 0, 0.01]]],
                        colors=[_C_WALL],
                    ),
                ],
            )
        else:
            t, h = 0.1, 0.5
            self._static_cached(
                ("room", W, H),
                "world/room",
                lambda: [
                    rr.Boxes3D(
                        centers=[
                            floor[0],
                            [W / 2, -t / 2, h / 2],
                            [W / 2, H + t / 2, h / 2],
                            [-t / 2, H / 2, h / 2],
                            [W + t / 2, H / 2, h / 2],
                        ],
                        half_sizes=[
                            floor[1],
                            [W / 2 + t, t / 2, h / 2],
                            [W / 2 + t, t / 2, h / 2],
                            [t / 2, H / 2, h / 2],
                            [t / 2, H / 2, h / 2],
                        ],
                        colors=[_C_FLOOR] + [_C_WALL] * 4,
                        fill_mode="solid",
                    )
                ],
            )
        gx, gy = lay.goal
        self._static(
            "world/goal",
            rr.Cylinders3D(
                lengths=[0.02],
                radii=[env.goal_tolerance_m],
                centers=[[gx, gy, 0.01]],
                colors=[_C_GOAL],
                fill_mode="solid",
                labels=["goal"],
            ),
        )
        # the scenario's true social bubble(s), Eq. 9
        ids = [p.id for p in lay.pedestrians]
        for gi, group in enumerate(lay.groups):
            cols = [ids.index(i) for i in group if i in ids]
            if not cols:
                continue
            pos = np.array([[[p.x, p.y] for p in o.pedestrians] for o in self.obs])[
                :, cols
            ]  # (T, m, 2)
            label = f"true group {list(group)}"
            ent = f"world/true_bubble/g{gi}"
            style = dict(colors=[_C_TRUE_BUBBLE], fill_mode="majorwireframe", labels=[label])
            if float(np.ptp(pos, axis=0).max()) <= 1e-6:  # members stand still: static
                c, r = bubble_of_group(pos[0], env.r_ped_m, planner.m_personal_m, planner.m_group_m)
                self._static(
                    ent,
                    rr.Cylinders3D(
                        lengths=[0.05], radii=[r], centers=[[c[0], c[1], 0.025]], **style
                    ),
                )
            else:
                cr = [
                    bubble_of_group(pos[k], env.r_ped_m, planner.m_personal_m, planner.m_group_m)
                    for k in range(len(pos))
                ]
                cs = np.array([c for c, _ in cr])
                rs = np.array([r for _, r in cr])
                self._send(
                    ent,
                    rr.Cylinders3D.columns(radii=rs, centers=np.c_[cs, np.full(len(rs), 0.025)]),
                )
                self._static(ent, rr.Cylinders3D.from_fields(lengths=[0.05], **style))

    def _log_geom(self, spec: _GeomSpec) -> None:
        s, color = spec.size, [spec.color]
        if spec.kind == "box":
            arch: Any = rr.Boxes3D(half_sizes=[s[:3]], colors=color, fill_mode="solid")
        elif spec.kind == "sphere":
            arch = rr.Ellipsoids3D(half_sizes=[[s[0]] * 3], colors=color, fill_mode="solid")
        elif spec.kind == "ellipsoid":
            arch = rr.Ellipsoids3D(half_sizes=[s[:3]], colors=color, fill_mode="solid")
        elif spec.kind == "capsule":
            arch = rr.Capsules3D(
                lengths=[2 * s[1]],
                radii=[s[0]],
                translations=[[0, 0, -s[1]]],
                colors=color,
                fill_mode="solid",
            )
        elif spec.kind == "cylinder":
            arch = rr.Cylinders3D(lengths=[2 * s[1]], radii=[s[0]], colors=color, fill_mode="solid")
        else:
            assert spec.mesh is not None
            arch = rr.Mesh3D(
                vertex_positions=spec.mesh[0],
                triangle_indices=spec.mesh[1],
                albedo_factor=spec.color,
            )
        self._static(
            spec.entity,
            rr.Transform3D(translation=spec.translation, quaternion=spec.quat_xyzw),
            arch,
        )

    def _geoms(self, entity: str, specs: list[_GeomSpec], pose: tuple | None = None) -> None:
        """All geoms of one body as one static chunk: one batch per shape kind (boxes,
        ellipsoids, capsules, cylinders; meshes on their own entities), optionally with the
        body's static pose. Identical bodies are built once per process."""
        meshes = [g for g in specs if g.mesh is not None]
        for spec in meshes:
            self._log_geom(replace(spec, entity=f"{entity}/mesh_{spec.gid}"))
        prims = [g for g in specs if g.mesh is None]
        if not prims and pose is None:
            return
        key = ("geoms", pose, tuple(g.key() for g in prims))
        self._static_cached(key, entity, lambda: _geom_batches(prims, pose))

    # -- bodies --------------------------------------------------------------------------------
    def _bodies(self) -> None:
        env = self.params.env
        T = len(self.obs)
        mj_poses = self.mj.poses() if self.mj is not None else {}
        tracked = self.mj.bodies if self.mj is not None else {}
        wc = self.wc
        r = env.r_wc_m
        if WHEELCHAIR in tracked:
            self._tracked_body(tracked[WHEELCHAIR], mj_poses)
            self._static_cached(
                ("label",),
                f"{WHEELCHAIR}/label",
                lambda: [
                    rr.Points3D(
                        [[0, 0, _WC_HEIGHT_M + 0.3]],
                        radii=[0.01],
                        labels=["wheelchair"],
                        colors=[_C_WC],
                    )
                ],
            )
        else:
            self._send(
                WHEELCHAIR,
                rr.Transform3D.columns(
                    translation=np.c_[wc[:, :2], np.zeros(T)], quaternion=_yaw_quat(wc[:, 2])
                ),
            )
            self._static_cached(
                ("wc", r),
                f"{WHEELCHAIR}/body",
                lambda: [
                    rr.Cylinders3D(
                        lengths=[_WC_HEIGHT_M],
                        radii=[r],
                        centers=[[0, 0, _WC_HEIGHT_M / 2]],
                        colors=[_C_WC],
                        fill_mode="solid",
                        labels=["wheelchair"],
                    ),
                    rr.Arrows3D(
                        vectors=[[1.5 * r, 0, 0]],
                        origins=[[0, 0, _WC_HEIGHT_M + 0.02]],
                        colors=[(250, 250, 250, 255)],
                        radii=[0.05],
                    ),
                ],
            )
        # pedestrians: (T, N, 5) = x, y, vx, vy, yaw, in the layout's id order
        ids = [p.id for p in self.layout.pedestrians] or [p.id for p in self.obs[0].pedestrians]
        col = {pid: j for j, pid in enumerate(ids)}
        P = np.full((T, len(ids), 5), np.nan)
        radius = np.full(len(ids), env.r_ped_m)
        for k, o in enumerate(self.obs):
            for p in o.pedestrians:
                j = col.get(p.id)
                if j is not None:
                    P[k, j] = (p.x, p.y, p.vx, p.vy, p.yaw)
                    radius[j] = p.radius_m
        present = ~np.isnan(P[:, :, 0]).any(axis=0)
        self._ped_xy, self._ped_radius = P[:, :, :2], radius  # reused for the clearance series
        colors = self._intent_colors(ids)  # (T, N)
        for j, pid in enumerate(ids):
            if not present[j]:
                continue
            ent = f"{PEDESTRIANS}/p{pid}"
            if ent in tracked:
                self._tracked_body(tracked[ent], mj_poses)
                self._static_cached(
                    ("label",),
                    f"{ent}/label",
                    lambda pid=pid: [
                        rr.Points3D(
                            [[0, 0, _PED_HEIGHT_M + 0.25]],
                            radii=[0.01],
                            labels=[f"p{pid}"],
                            colors=[_C_PED],
                        )
                    ],
                )
                continue
            yaw = P[:, j, 4]
            c, sn = np.cos(yaw), np.sin(yaw)
            vx, vy = P[:, j, 2], P[:, j, 3]
            v_local = np.c_[
                c * vx + sn * vy, -sn * vx + c * vy, np.zeros(T)
            ]  # velocity in the body frame
            self._send(
                ent,
                [
                    *rr.Transform3D.columns(
                        translation=np.c_[P[:, j, :2], np.zeros(T)], quaternion=_yaw_quat(yaw)
                    ),
                    *rr.Arrows3D.columns(
                        vectors=v_local, origins=np.tile([0.0, 0.0, 0.05], (T, 1))
                    ),
                    *_style(rr.Arrows3D, T, colors=_C_PED, radii=0.03),
                ],
            )
            rj = float(radius[j])
            body = f"{ent}/body"
            # colour = SAATT's chosen intent for this pedestrian (orange otherwise)
            if self.decisions and (colors[:, j] != colors[0, j]).any():
                self._send(body, rr.Capsules3D.columns(colors=colors[:, j]))
                color_kw: dict[str, Any] = {}
            else:
                color_kw = {"colors": [int(colors[0, j])]}
            self._static_cached(
                ("ped", rj, tuple(color_kw.get("colors", ()))),
                body,
                lambda rj=rj, pid=pid, color_kw=color_kw: [
                    rr.Capsules3D.from_fields(
                        lengths=[_PED_HEIGHT_M - 2 * rj],
                        radii=[rj],
                        translations=[[0, 0, rj]],
                        fill_mode="solid",
                        labels=[f"p{pid}"],
                        **color_kw,
                    ),
                    rr.Arrows3D(
                        vectors=[[1.5 * rj, 0, 0]],
                        origins=[[0, 0, 1.2]],
                        colors=[(250, 250, 250, 255)],
                        radii=[0.03],
                    ),
                ],
            )

    def _tracked_body(
        self, tb: _TrackedBody, poses: dict[str, tuple[np.ndarray, np.ndarray]]
    ) -> None:
        p, q = poses[tb.entity]
        self._send(tb.entity, rr.Transform3D.columns(translation=p, quaternion=q))
        by_entity: dict[str, list[_GeomSpec]] = {}
        for spec in tb.geoms:
            by_entity.setdefault(spec.entity, []).append(spec)
        static_pose: dict[str, tuple] = {}
        for _, ent in tb.children:
            cp, cq = poses[ent]
            if (
                len(cp)
                and float(np.ptp(cp, axis=0).max()) < 1e-6
                and float(np.ptp(cq, axis=0).max()) < 1e-6
            ):
                # rigidly attached to the root (seat, occupant...): one static pose
                static_pose[ent] = (
                    tuple(float(v) for v in np.round(cp[0], 7)),
                    tuple(float(v) for v in np.round(cq[0], 7)),
                )
            else:
                self._send(ent, rr.Transform3D.columns(translation=cp, quaternion=cq))
        for ent in set(by_entity) | set(static_pose):
            self._geoms(ent, by_entity.get(ent, []), static_pose.get(ent))

    def _intent_colors(self, ped_ids: list[int]) -> np.ndarray:
        """(T, N) packed RGBA per observation and pedestrian: SAATT's chosen intent, else orange."""
        default = _pack(_C_PED)
        packed = {k: _pack(v) for k, v in _C_INTENT.items()}
        out = np.full((len(self.obs), len(ped_ids)), default, np.uint32)
        last: list[int] | None = None
        for k in range(len(self.obs)):
            if k < len(self.decisions):
                intents = _chosen_intents(self.decisions[k])
                last = (
                    [packed.get(intents.get(pid, ""), default) for pid in ped_ids]
                    if intents is not None
                    else None
                )
            if last is not None:
                out[k] = last
        return out

    # -- trail, waypoint, plan ---------------------------------------------------------------
    def _trail_and_waypoint(self) -> None:
        xy = self.wc[:, :2]
        T = len(xy)
        L = max(1, min(T, _TRAIL_MAX_POINTS))
        idx = _trail_indices(T, L)  # (T, L): strip k is the path up to step k, padded
        strips = np.dstack([xy[idx], np.full((T, L), 0.02)]).astype(np.float32)
        self._send(
            "world/trail",
            [
                *rr.LineStrips3D.columns(strips=strips),
                *_style(rr.LineStrips3D, T, colors=_C_TRAIL, radii=0.03),
            ],
        )
        if not self.decisions:
            return
        wp = np.array([d.waypoint for d in self.decisions], float)
        labels = [f"v_ref {d.v_ref:.2f} m/s" for d in self.decisions]
        self._send(
            "world/waypoint",
            [
                *rr.Points3D.columns(positions=np.c_[wp, np.full(len(wp), 0.05)], labels=labels),
                *_style(rr.Points3D, len(wp), colors=_C_WAYPOINT, radii=0.1),
            ],
            self.d_steps,
            self.d_times,
        )

    def _plan(self) -> None:
        ds = self.decisions
        if not ds:
            return
        st, tt = self.d_steps, self.d_times
        wc = self.wc[: len(ds), :2]
        plans = [d.plan or {} for d in ds]
        if any("path" in p for p in plans):
            strips, n = [], []
            for p in plans:
                path = np.asarray(p.get("path") or [], float).reshape(-1, 2)
                ok = len(path) >= 2
                if ok:
                    strips.append(np.c_[path, np.full(len(path), 0.03)])
                n.append(int(ok))
            self._send(
                "world/plan/path",
                [
                    *rr.LineStrips3D.columns(strips=strips).partition(n),
                    *_style(rr.LineStrips3D, len(n), colors=_C_PATH, radii=0.03, labels="A* path"),
                ],
                st,
                tt,
            )
        if any("force" in p for p in plans):
            vec, org, n = [], [], []
            for k, p in enumerate(plans):
                f = p.get("force")
                ok = f is not None and len(f) >= 2
                if ok:
                    vec.append([float(f[0]), float(f[1]), 0.0])
                    org.append([wc[k, 0], wc[k, 1], 1.1])
                n.append(int(ok))
            self._send(
                "world/plan/force",
                [
                    *rr.Arrows3D.columns(
                        vectors=np.asarray(vec, float).reshape(-1, 3),
                        origins=np.asarray(org, float).reshape(-1, 3),
                    ).partition(n),
                    *_style(
                        rr.Arrows3D, len(n), colors=_C_FORCE, radii=0.05, labels="SFM net force"
                    ),
                ],
                st,
                tt,
            )
        if any("detour" in p for p in plans):
            pts, n = [], []
            for p in plans:
                det = p.get("detour")
                ok = det is not None and len(det) >= 2
                if ok:
                    pts.append([float(det[0]), float(det[1]), 0.05])
                n.append(int(ok))
            self._send(
                "world/plan/detour",
                [
                    *rr.Points3D.columns(positions=np.asarray(pts, float).reshape(-1, 3)).partition(
                        n
                    ),
                    *_style(rr.Points3D, len(n), colors=_C_DETOUR, radii=0.15, labels="detour"),
                ],
                st,
                tt,
            )
        if any("bubbles" in p for p in plans):
            cs, rs, labs, n = [], [], [], []
            for p in plans:
                bubbles = p.get("bubbles") or []
                for b in bubbles:
                    cs.append([float(b["centre"][0]), float(b["centre"][1]), 0.04])
                    rs.append(float(b.get("radius", b.get("radius_m", 0.0))))
                    labs.append(f"detected bubble {list(b.get('members', []))}")
                n.append(len(bubbles))
            self._send(
                "world/plan/bubbles",
                [
                    *rr.Cylinders3D.columns(
                        centers=np.asarray(cs, float).reshape(-1, 3), radii=rs, labels=labs
                    ).partition(n),
                    *_style(rr.Cylinders3D, len(n), lengths=0.08, colors=_C_DET_BUBBLE),
                ],
                st,
                tt,
            )
            # (a per-row fill mode converts every row's enum in Python: static is cheaper)
            self._static_cached(
                ("wire",),
                "world/plan/bubbles",
                lambda: [rr.Cylinders3D.from_fields(fill_mode="majorwireframe")],
            )

    # -- decisions as text --------------------------------------------------------------------
    def _decision_text(self) -> None:
        ds = self.decisions
        if not ds:
            return
        st, tt = self.d_steps, self.d_times
        keep = [i for i, d in enumerate(ds) if d.rationale]
        if keep:
            self._send(
                RATIONALE,
                rr.TextLog.columns(
                    text=[ds[i].rationale for i in keep], level=["INFO"] * len(keep)
                ),
                *self._at(keep),
            )
        chosen_rows, chosen_idx = [], []
        described: dict[Any, str] = {}  # the chosen hypothesis rarely changes between steps
        for i, d in enumerate(ds):
            plan = d.plan or {}
            key = None
            if not d.scored and isinstance(plan.get("chosen_intents"), dict):
                key = (
                    tuple(sorted(plan["chosen_intents"].items())),
                    repr(plan.get("chosen_groups")),
                    str(plan.get("chosen_rationale", "")),
                )
            text = described.get(key) if key is not None else None
            if text is None:
                h = _chosen(d)
                if h is None:
                    continue
                text = _describe(h)
                if key is not None:
                    described[key] = text
            score = ""
            if d.scored and d.chosen is not None:
                score = f" S_total={d.scored[d.chosen].s_total:.2f}"
            elif (
                isinstance(d.plan.get("scores"), list)
                and d.chosen is not None
                and d.chosen < len(d.plan["scores"])
            ):
                score = f" S_total={float(d.plan['scores'][d.chosen]):.2f}"
            chosen_rows.append(f"chosen #{d.chosen}{score}: {text}")
            chosen_idx.append(i)
        if chosen_idx:
            self._send(
                CHOSEN,
                rr.TextLog.columns(text=chosen_rows, level=["INFO"] * len(chosen_rows)),
                *self._at(chosen_idx),
            )
        hyp_rows, hyp_levels, hyp_idx = [], [], []
        doc_rows: list[str] = []
        doc_idx: list[int] = []
        for i, d in enumerate(ds):
            if d.llm_called and d.scored:
                for j, sh in enumerate(d.scored):
                    star = "*" if j == d.chosen else " "
                    hyp_rows.append(
                        f"H{j}{star} S_total={sh.s_total:.2f} S_safety={sh.s_safety:.2f} "
                        f"S_progress={sh.s_progress:.2f} n_coll={sh.n_coll} "
                        f"bubble_violation={sh.bubble_violation}: {_describe(sh.hypothesis)}"
                    )
                    hyp_levels.append("WARN" if sh.hypothesis.fallback else "DEBUG")
                    hyp_idx.append(i)
            if d.llm_called and (d.scored or d.llm_record is not None):
                doc = _hypothesis_table(d) if d.scored else f"### LLM call at step {d.step}"
                if d.llm_record is not None:
                    doc += (
                        "\n\n#### LLM record\n\n```json\n"
                        + json.dumps(d.llm_record, indent=2, default=str)
                        + "\n```"
                    )
                doc_rows.append(doc)
                doc_idx.append(i)
        if hyp_idx:
            self._send(
                HYPOTHESES,
                rr.TextLog.columns(text=hyp_rows, level=hyp_levels),
                st[hyp_idx],
                tt[hyp_idx],
            )
        if doc_idx:
            self._send(
                HYPOTHESIS_TABLE, rr.TextDocument.columns(text=doc_rows), st[doc_idx], tt[doc_idx]
            )
            self._static_cached(
                ("md",),
                HYPOTHESIS_TABLE,
                lambda: [rr.TextDocument.from_fields(media_type="text/markdown")],
            )

    # -- time series ------------------------------------------------------------------------------
    def _series(self) -> None:
        # Series names and colours come from the entity names and the viewer's defaults:
        # one static styling message per series would cost more than the series itself.
        env = self.params.env
        v = np.array([o.wheelchair.v for o in self.obs])
        self._send("series/v", rr.Scalars.columns(scalars=v))
        self._send(
            "series/omega",
            rr.Scalars.columns(scalars=np.array([o.wheelchair.omega for o in self.obs])),
        )
        if len(v) >= 3:
            jerk = (v[2:] - 2 * v[1:-1] + v[:-2]) / env.dt_s**2
            self._send(
                "series/jerk", rr.Scalars.columns(scalars=jerk), self.steps[2:], self.times[2:]
            )
        if self.decisions:
            self._send(
                "series/v_ref",
                rr.Scalars.columns(scalars=np.array([d.v_ref for d in self.decisions], float)),
                self.d_steps,
                self.d_times,
            )
        if any(o.pedestrians for o in self.obs):
            ped_xy = getattr(self, "_ped_xy", None)
            if ped_xy is not None and ped_xy.shape[1]:
                dist = (
                    np.linalg.norm(ped_xy - self.wc[:, None, :2], axis=2)
                    - env.r_wc_m
                    - self._ped_radius[None, :]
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
                        for o in self.obs
                    ]
                )
            self._send("series/clearance", rr.Scalars.columns(scalars=clr))
        if self.mj is not None and self.mj.contact:
            self._send(
                "series/contact_force", rr.Scalars.columns(scalars=np.array(self.mj.contact, float))
            )
        lat_idx, lat = [], []
        for i, d in enumerate(self.decisions):
            if d.llm_called and d.llm_record:
                value = d.llm_record.get("latency_s")
                if isinstance(value, (int, float)) and math.isfinite(float(value)):
                    lat_idx.append(i)
                    lat.append(float(value))
        if lat_idx:
            self._send(
                "series/llm_latency",
                rr.Scalars.columns(scalars=lat),
                self.d_steps[lat_idx],
                self.d_times[lat_idx],
            )
            self._static_cached(
                ("points",),
                "series/llm_latency",
                lambda: [
                    rr.SeriesPoints(
                        markers=["circle"], marker_sizes=[4.0], colors=[(250, 200, 60, 255)]
                    )
                ],
            )


def _style(archetype: Any, rows: int, **fields: Any) -> Any:
    """Columns repeating one value per row (colour, radius, label...): styling that rides
    in the entity's own chunk instead of a separate static one."""
    cols: dict[str, Any] = {}
    for key, value in fields.items():
        if key == "colors":
            cols[key] = np.full(rows, _pack(value), np.uint32)
        elif isinstance(value, str):
            cols[key] = [value] * rows
        else:
            cols[key] = np.full(rows, float(value))
    return archetype.columns(**cols)


def _index(steps: np.ndarray, times: np.ndarray) -> list[rr.TimeColumn]:
    return [
        rr.TimeColumn("step", sequence=np.asarray(steps, np.int64)),
        rr.TimeColumn("sim_time", duration=np.asarray(times, float)),
    ]


def _pack(c: tuple[int, int, int, int]) -> int:
    return (c[0] << 24) | (c[1] << 16) | (c[2] << 8) | c[3]


def _geom_batches(specs: list[_GeomSpec], pose: tuple | None) -> list[Any]:
    """Archetypes drawing ``specs`` (no meshes) in their body's frame, plus the pose."""
    out: list[Any] = []
    if pose is not None:
        out.append(rr.Transform3D(translation=pose[0], quaternion=pose[1]))
    kinds: dict[str, list[_GeomSpec]] = {}
    for g in specs:
        kinds.setdefault("ellipsoid" if g.kind == "sphere" else g.kind, []).append(g)
    for kind, gs in kinds.items():
        pos = np.array([g.translation for g in gs], float)
        quat = np.array([g.quat_xyzw for g in gs], float)
        colors = [g.color for g in gs]
        if kind == "box":
            out.append(
                rr.Boxes3D(
                    half_sizes=[g.size[:3] for g in gs],
                    centers=pos,
                    quaternions=quat,
                    colors=colors,
                    fill_mode="solid",
                )
            )
        elif kind == "ellipsoid":
            half = [[g.size[0]] * 3 if g.kind == "sphere" else list(g.size[:3]) for g in gs]
            out.append(
                rr.Ellipsoids3D(
                    half_sizes=half, centers=pos, quaternions=quat, colors=colors, fill_mode="solid"
                )
            )
        elif kind == "capsule":
            # rerun's capsule runs from its origin along +z; MuJoCo's is centred
            wxyz = np.c_[quat[:, 3], quat[:, :3]]
            base = pos + _quat_rotate_wxyz(wxyz, np.array([[0.0, 0.0, -g.size[1]] for g in gs]))
            out.append(
                rr.Capsules3D(
                    lengths=[2 * g.size[1] for g in gs],
                    radii=[g.size[0] for g in gs],
                    translations=base,
                    quaternions=quat,
                    colors=colors,
                    fill_mode="solid",
                )
            )
        elif kind == "cylinder":
            out.append(
                rr.Cylinders3D(
                    lengths=[2 * g.size[1] for g in gs],
                    radii=[g.size[0] for g in gs],
                    centers=pos,
                    quaternions=quat,
                    colors=colors,
                    fill_mode="solid",
                )
            )
    return out


def _trail_indices(T: int, L: int) -> np.ndarray:
    """(T, L) indices: row k runs from step 0 to step k (at most L points, evenly
    subsampled), padded with k so every row has L points (zero-length segments)."""
    k = np.arange(T)[:, None]
    j = np.arange(L)[None, :]
    if L < 2:
        return np.broadcast_to(k, (T, L)).copy()
    short = np.minimum(j, k)
    long = np.rint(j * k / (L - 1)).astype(int)
    return np.where(k + 1 <= L, short, long)


def _chosen_intents(d: Decision) -> dict[int, str] | None:
    """The decision's chosen intents per pedestrian id (cheap: no Hypothesis built)."""
    plan = d.plan or {}
    intents = plan.get("chosen_intents")
    if isinstance(intents, dict):
        return {int(k): str(v) for k, v in intents.items()}
    h = d.chosen_hypothesis
    return dict(h.intents) if h is not None else None


def _chosen(d: Decision) -> Hypothesis | None:
    """The decision's chosen hypothesis: from ``scored`` at LLM calls, else from its plan."""
    h = d.chosen_hypothesis
    if h is not None:
        return h
    plan = d.plan or {}
    if "chosen_intents" in plan:
        return Hypothesis.make(
            {int(k): str(v) for k, v in (plan.get("chosen_intents") or {}).items()},
            plan.get("chosen_groups") or [],
            str(plan.get("chosen_rationale", "")),
        )
    return None


@functools.lru_cache(maxsize=4096)
def _describe(h: Hypothesis) -> str:
    intents = ", ".join(f"p{pid}={intent}" for pid, intent in h.intents) or "no pedestrians"
    groups = "; groups " + " ".join(str(list(g)) for g in h.groups) if h.groups else ""
    fb = " [fallback]" if h.fallback else ""
    return f"{intents}{groups}{fb} — {h.rationale}"


def _hypothesis_table(d: Decision) -> str:
    lines = [
        f"### LLM call at step {d.step} ({len(d.scored)} hypotheses, chosen #{d.chosen})",
        "",
        "| # | intents | groups | S_safety | S_progress | n_coll | bubble | S_total | rationale |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for j, sh in enumerate(d.scored):
        h = sh.hypothesis
        intents = ", ".join(f"p{pid}={i}" for pid, i in h.intents)
        groups = " ".join(str(list(g)) for g in h.groups)
        mark = f"**{j}**" if j == d.chosen else str(j)
        rationale = h.rationale.replace("|", "\\|").replace("\n", " ")
        lines.append(
            f"| {mark} | {intents} | {groups} | {sh.s_safety:.2f} | {sh.s_progress:.2f} | {sh.n_coll} | "
            f"{'yes' if sh.bubble_violation else 'no'} | {sh.s_total:.2f} | {rationale}{' (fallback)' if h.fallback else ''} |"
        )
    return "\n".join(lines)
