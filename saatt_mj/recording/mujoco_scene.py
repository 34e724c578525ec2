"""The world's own shapes in a recording (MuJoCo bodies and geoms, ``types.WorldScene``).

:class:`RecordedScene` keeps, during the episode, the poses of the scene's bodies and the
contact force the world reports (a copy per step, microseconds); the functions below
draw the bodies' geoms (one static chunk per body, one batch per shape kind; identical
bodies built once per process) and their poses.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import rerun as rr

from saatt_mj.geometry import quat_conj, quat_mul, quat_rotate, wxyz_to_xyzw
from saatt_mj.recording.entities import PEDESTRIANS, WHEELCHAIR
from saatt_mj.types import SceneGeom, World, WorldScene

if TYPE_CHECKING:
    from saatt_mj.recording.writer import Writer


@dataclass
class TrackedBody:
    """An entity drawn from a body tree: its root's pose column, the other bodies'
    (column, entity path) and the shapes (entity path, geom) in their bodies' frames."""

    entity: str
    root: int
    children: list[tuple[int, str]] = field(default_factory=list)
    geoms: list[tuple[str, SceneGeom]] = field(default_factory=list)


class RecordedScene:
    """A world's scene and, per recorded step, its bodies' poses and contact force."""

    def __init__(self, scene: WorldScene) -> None:
        self.bodies: dict[str, TrackedBody] = {}
        for e in scene.entities:
            entity = WHEELCHAIR if e.ped_id is None else f"{PEDESTRIANS}/p{e.ped_id}"
            paths = [f"{entity}/mjcf"] + [
                f"{entity}/mjcf/{rr.escape_entity_path_part(name)}" for _, name in e.bodies[1:]
            ]
            self.bodies[entity] = TrackedBody(
                entity=entity,
                root=e.bodies[0][0],
                children=[(col, paths[j]) for j, (col, _) in enumerate(e.bodies) if j > 0],
                geoms=[(paths[j], g) for j, g in e.geoms],
            )
        self.static_geoms: list[SceneGeom] = list(scene.static_geoms)
        self.xpos: list[np.ndarray] = []
        self.xquat: list[np.ndarray] = []
        self.contact: list[float] = []

    def sample(self, world: World) -> None:
        """Copy the bodies' poses and the world's contact force for this step."""
        xpos, xquat = world.body_poses()
        self.xpos.append(xpos)
        self.xquat.append(xquat)
        force = world.contact_force_n()
        if force is not None:
            self.contact.append(force)

    def poses(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """entity -> (translations (T, 3), quaternions xyzw (T, 4)); children relative to root."""
        xpos = np.stack(self.xpos)  # (T, n, 3)
        xquat = np.stack(self.xquat)  # (T, n, 4) wxyz
        out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for tb in self.bodies.values():
            rp, rq = xpos[:, tb.root], xquat[:, tb.root]
            out[tb.entity] = (rp, wxyz_to_xyzw(rq))
            inv = quat_conj(rq)
            for col, ent in tb.children:
                p = quat_rotate(inv, xpos[:, col] - rp)
                q = quat_mul(inv, xquat[:, col])
                out[ent] = (p, wxyz_to_xyzw(q))
        return out


def tracked_body(
    w: Writer, tb: TrackedBody, poses: dict[str, tuple[np.ndarray, np.ndarray]]
) -> None:
    """A body tree of the world's scene: root pose per step, rigid parts static."""
    p, q = poses[tb.entity]
    w.send(tb.entity, rr.Transform3D.columns(translation=p, quaternion=q))
    by_entity: dict[str, list[SceneGeom]] = {}
    for ent, spec in tb.geoms:
        by_entity.setdefault(ent, []).append(spec)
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
            w.send(ent, rr.Transform3D.columns(translation=cp, quaternion=cq))
    for ent in set(by_entity) | set(static_pose):
        draw_geoms(w, ent, by_entity.get(ent, []), static_pose.get(ent))


def draw_geoms(w: Writer, entity: str, specs: list[SceneGeom], pose: tuple | None = None) -> None:
    """All geoms of one body as one static chunk: one batch per shape kind (boxes,
    ellipsoids, capsules, cylinders; meshes on their own entities), optionally with the
    body's static pose. Identical bodies are built once per process."""
    meshes = [g for g in specs if g.mesh is not None]
    for spec in meshes:
        log_geom(w, f"{entity}/mesh_{spec.gid}", spec)
    prims = [g for g in specs if g.mesh is None]
    if not prims and pose is None:
        return
    key = ("geoms", pose, tuple(g.key() for g in prims))
    w.static_cached(key, entity, lambda: geom_batches(prims, pose))


def log_geom(w: Writer, entity: str, spec: SceneGeom) -> None:
    """One geom as its own static entity (meshes)."""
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
    w.static(
        entity,
        rr.Transform3D(translation=spec.translation, quaternion=spec.quat_xyzw),
        arch,
    )


def geom_batches(specs: list[SceneGeom], pose: tuple | None) -> list[Any]:
    """Archetypes drawing ``specs`` (no meshes) in their body's frame, plus the pose."""
    out: list[Any] = []
    if pose is not None:
        out.append(rr.Transform3D(translation=pose[0], quaternion=pose[1]))
    kinds: dict[str, list[SceneGeom]] = {}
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
            base = pos + quat_rotate(wxyz, np.array([[0.0, 0.0, -g.size[1]] for g in gs]))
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
