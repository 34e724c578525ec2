"""Preview images of the MJCF models (MuJoCo Menagerie's convention: one per model folder).

``MUJOCO_GL=egl python -m saatt_mj.view.asset_previews [--out-root assets/mjcf]`` renders
each model's ``scene.xml`` in its ``home`` keyframe (the room has no degrees of freedom
and no keyframe) with MuJoCo's offscreen renderer and writes ``<folder>/preview.png``
(``articulated_preview.png`` for the articulated pedestrian), 640 x 480 px.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

# (scene file, image name, camera lookat (m), distance (m), azimuth, elevation (deg))
PREVIEWS = (
    ("wheelchair/scene.xml", "wheelchair/preview.png", (0.0, 0.0, 0.6), 2.6, 215.0, -18.0),
    ("pedestrian/scene.xml", "pedestrian/preview.png", (0.0, 0.0, 0.9), 3.6, 210.0, -12.0),
    (
        "pedestrian/articulated_scene.xml",
        "pedestrian/articulated_preview.png",
        (0.0, 0.0, 0.9),
        3.4,
        210.0,
        -10.0,
    ),
    ("room/scene.xml", "room/preview.png", (5.0, 5.0, 0.0), 15.0, 90.0, -55.0),
)


def render_previews(root: Path, width: int = 640, height: int = 480) -> list[Path]:
    """Render every preview under ``root`` (the ``assets/mjcf`` folder); returns the files."""
    import mujoco
    from PIL import Image

    out = []
    for scene, image, lookat, distance, azimuth, elevation in PREVIEWS:
        model = mujoco.MjModel.from_xml_path(str(root / scene))
        data = mujoco.MjData(model)
        key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
        if key >= 0:
            mujoco.mj_resetDataKeyframe(model, data, key)
        mujoco.mj_forward(model, data)
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = lookat
        cam.distance, cam.azimuth, cam.elevation = distance, azimuth, elevation
        with mujoco.Renderer(model, height, width) as renderer:
            renderer.update_scene(data, camera=cam)
            pixels = renderer.render()
        path = root / image
        Image.fromarray(pixels).quantize(colors=128).save(path, optimize=True)
        out.append(path)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m saatt_mj.view.asset_previews")
    p.add_argument("--out-root", type=Path, default=None, help="the assets/mjcf folder")
    args = p.parse_args(argv)
    if os.environ.get("MUJOCO_GL", "disable") == "disable":
        print("error: set MUJOCO_GL=egl (or osmesa) to render", file=sys.stderr)
        return 2
    from saatt_mj.physics.constants import mjcf_dir

    for path in render_previews(args.out_root or mjcf_dir()):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
