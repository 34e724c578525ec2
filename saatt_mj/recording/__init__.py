"""Rerun recordings of episodes: one ``.rrd`` per episode plus a default layout (``.rbl``).

``recorder`` is the one module that writes rerun data; ``reader`` reads recordings back
(for tests and ``python -m saatt_mj.view``); :mod:`saatt_mj.benches.recording` measures
the recording overhead.
"""

from saatt_mj.recording.reader import (
    EpisodeEntry,
    RecordingContents,
    list_episodes,
    read_recording,
    resolve_episode,
    validate_recording,
)
from saatt_mj.recording.recorder import (
    APP_ID,
    LAYOUT_FILE,
    RECORDINGS_DIR,
    EpisodeRecorder,
    default_blueprint,
    episode_name,
    find_mujoco,
    recording_path,
    save_layout,
)

__all__ = [
    "APP_ID",
    "LAYOUT_FILE",
    "RECORDINGS_DIR",
    "EpisodeEntry",
    "EpisodeRecorder",
    "RecordingContents",
    "default_blueprint",
    "episode_name",
    "find_mujoco",
    "list_episodes",
    "read_recording",
    "recording_path",
    "resolve_episode",
    "save_layout",
    "validate_recording",
]
