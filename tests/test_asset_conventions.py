"""MuJoCo Menagerie's model-folder conventions for assets/mjcf (issue 17.8): a LICENSE and
a README stating the minimum MuJoCo version per folder, a ``home`` keyframe in every scene
with degrees of freedom (the chair rests in it), and a preview image."""

from __future__ import annotations

import re

import mujoco
import numpy as np
import pytest
from PIL import Image

from saatt_mj.physics import constants as C
from saatt_mj.view.asset_previews import PREVIEWS

FOLDERS = sorted(p for p in C.mjcf_dir().iterdir() if p.is_dir())
SCENES = sorted({*C.mjcf_dir().glob("*/scene.xml"), *C.mjcf_dir().glob("*/*_scene.xml")}, key=str)


def _version(text: str) -> tuple[int, ...]:
    return tuple(int(x) for x in text.split("."))


@pytest.mark.parametrize("folder", FOLDERS, ids=lambda p: p.name)
def test_license_and_minimum_version(folder):
    lic = (folder / "LICENSE").read_text()
    assert "Apache License" in lic and "Version 2.0" in lic
    installed = _version(mujoco.__version__.split("+")[0])[:2]
    for readme in folder.glob("README*.md"):
        m = re.search(r"Requires \*\*MuJoCo (\d+\.\d+) or later\*\*", readme.read_text())
        assert m, f"{readme} does not state the minimum MuJoCo version"
        assert _version(m.group(1)) <= installed, (readme, m.group(1), mujoco.__version__)


@pytest.mark.parametrize("path", SCENES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_home_keyframe(path):
    model = mujoco.MjModel.from_xml_path(str(path))
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    if model.nq == 0:
        assert key < 0  # nothing to pose (the room)
        return
    assert key >= 0, f"{path} has no 'home' keyframe"
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, key)
    mujoco.mj_forward(model, data)
    assert not data.warning.number.any()
    if model.nu:  # an actuated model at home stays there (the chair on its wheels)
        start = data.qpos.copy()
        for _ in range(int(round(1.0 / model.opt.timestep))):
            mujoco.mj_step(model, data)
        assert np.abs(data.qpos[:3] - start[:3]).max() < 1e-3
        assert np.abs(data.qvel).max() < 1e-3


@pytest.mark.parametrize("spec", PREVIEWS, ids=lambda s: s[1])
def test_preview_image(spec):
    path = C.mjcf_dir() / spec[1]
    with Image.open(path) as img:
        assert img.format == "PNG" and img.size == (640, 480)
        assert np.asarray(img.convert("L")).std() > 5  # not a blank frame
    readmes = " ".join(p.read_text() for p in path.parent.glob("README*.md"))
    assert f"]({path.name})" in readmes
