"""The paper's eight metrics, one function over a control-rate trajectory (both worlds)."""

from saatt_mj.metrics.core import METRIC_NAMES, bubble_of_group, compute_metrics

__all__ = ["METRIC_NAMES", "bubble_of_group", "compute_metrics"]
