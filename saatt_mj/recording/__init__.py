"""Rerun recordings of episodes: one ``.rrd`` per episode plus a default layout (``.rbl``).

``recorder`` writes them (with ``writer``, ``world3d``, ``mujoco_scene``, ``text``;
``entities`` names the entity paths, ``blueprint`` the layout); ``reader`` reads recordings back
(for tests and ``python -m saatt_mj.view``); :mod:`saatt_mj.benches.recording` measures
the recording overhead.
"""

from saatt_mj.recording.blueprint import default_blueprint, save_layout
from saatt_mj.recording.entities import (
    APP_ID,
    LAYOUT_FILE,
    RECORDINGS_DIR,
    episode_name,
    recording_path,
)
from saatt_mj.recording.reader import (
    EpisodeEntry,
    RecordingContents,
    list_episodes,
    read_recording,
    resolve_episode,
    validate_recording,
)
from saatt_mj.recording.recorder import EpisodeRecorder

__all__ = [
    "APP_ID",
    "LAYOUT_FILE",
    "RECORDINGS_DIR",
    "EpisodeEntry",
    "EpisodeRecorder",
    "RecordingContents",
    "default_blueprint",
    "episode_name",
    "list_episodes",
    "read_recording",
    "recording_path",
    "resolve_episode",
    "save_layout",
    "validate_recording",
]
