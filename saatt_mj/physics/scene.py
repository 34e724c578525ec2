"""What the MuJoCo world shows a recorder: its bodies and their geoms (``types.WorldScene``).

The wheelchair is the subtree of its attachment frame, each pedestrian the subtree of
its entity's top body (the moving body below the static attachment frame); every other
body is static scenery, drawn at its pose at reset. Geoms in MuJoCo's viewer groups 0-2
are drawn (all of a body's geoms when none is in those groups); planes, height fields
and SDFs are not.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from dm_control import mjcf

from saatt_mj.types import SceneEntity, SceneGeom, WorldScene

_KINDS = {
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    int(mujoco.mjtGeom.mjGEOM_MESH): "mesh",
}


def subtree(model: Any, body: int) -> list[int]:
    """``body`` and its descendants, ascending (MuJoCo numbers children after parents)."""
    out = {body}
    for b in range(body + 1, model.nbody):
        if int(model.body_parentid[b]) in out:
            out.add(b)
    return sorted(out)


def visible_geoms(model: Any, body_ids: set[int]) -> list[int]:
    """Geoms of ``body_ids`` in the groups MuJoCo's viewer shows (0-2), else all of them."""
    geoms = [g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in body_ids]
    shown = [g for g in geoms if int(model.geom_group[g]) <= 2]
    return shown or geoms


def geom_color(model: Any, g: int) -> tuple[int, int, int, int]:
    """RGBA 0-255 of a geom (its material's colour where it has one)."""
    rgba = model.geom_rgba[g]
    matid = int(model.geom_matid[g])
    if matid >= 0:
        rgba = model.mat_rgba[matid]
    return tuple(int(round(float(c) * 255)) for c in np.clip(rgba, 0.0, 1.0))  # type: ignore[return-value]


def scene_geom(model: Any, g: int, pos: np.ndarray, quat_wxyz: np.ndarray) -> SceneGeom | None:
    """Geom ``g`` at ``pos`` / ``quat_wxyz`` (its body frame or the world frame)."""
    kind = _KINDS.get(int(model.geom_type[g]))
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
    return SceneGeom(
        kind=kind,
        size=tuple(float(s) for s in model.geom_size[g]),
        translation=tuple(float(v) for v in pos),  # type: ignore[arg-type]
        quat_xyzw=(float(q[1]), float(q[2]), float(q[3]), float(q[0])),
        color=geom_color(model, g),
        mesh=mesh,
        gid=g,
    )


def _short_name(model: Any, b: int) -> str:
    """``wheelchair/seat`` -> ``seat_<id>`` (``body<id>_<id>`` when unnamed)."""
    name = (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or "").rsplit("/", 1)[-1]
    return f"{name or f'body{b}'}_{b}"


def build_scene(physics: Any, task: Any) -> tuple[WorldScene, np.ndarray]:
    """The scene of a compiled task at reset, and the body ids its poses are read from.

    ``physics`` is the composer environment's ``mjcf.Physics``; ``task`` its
    :class:`~saatt_mj.physics.task.SocialNavTask`.
    """
    model, data = physics.model.ptr, physics.data.ptr
    roots: list[tuple[int | None, int]] = [
        (None, int(physics.bind(mjcf.get_attachment_frame(task.wheelchair.mjcf_model)).element_id))
    ]
    for script, ped in zip(task.layout.pedestrians, task.pedestrians, strict=True):
        top = ped.mjcf_model.worldbody.body[0]
        roots.append((script.id, int(physics.bind(top).element_id)))
    ids: list[int] = [root for _, root in roots]
    entities = []
    tracked: set[int] = set()
    for ped_id, root in roots:
        bodies = subtree(model, root)
        tracked.update(bodies)
        cols = [ids.index(root)]
        for b in bodies[1:]:
            cols.append(len(ids))
            ids.append(b)
        geoms = []
        for j, b in enumerate(bodies):
            for g in visible_geoms(model, {b}):
                spec = scene_geom(model, g, model.geom_pos[g], model.geom_quat[g])
                if spec is not None:
                    geoms.append((j, spec))
        names = [""] + [_short_name(model, b) for b in bodies[1:]]
        entities.append(SceneEntity(ped_id, tuple(zip(cols, names, strict=True)), tuple(geoms)))
    static = []
    quat = np.zeros(4)
    for g in visible_geoms(model, set(range(model.nbody)) - tracked):
        mujoco.mju_mat2Quat(quat, np.asarray(data.geom_xmat[g], float).reshape(9))
        spec = scene_geom(model, g, data.geom_xpos[g], quat)
        if spec is not None:
            static.append(spec)
    return WorldScene(tuple(entities), tuple(static)), np.array(ids, int)
