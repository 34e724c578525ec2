"""The paper's eight metrics, functions over a control-rate trajectory (both worlds)."""

from saatt_mj.metrics.core import METRIC_NAMES, EpisodeData, bubble_of_group, compute_metrics

__all__ = ["METRIC_NAMES", "EpisodeData", "bubble_of_group", "compute_metrics"]
