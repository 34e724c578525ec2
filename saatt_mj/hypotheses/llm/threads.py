"""How many threads a decode step may use: the cores nobody else is using right now.

Under CPU contention an OpenMP team wider than the free cores waits at every barrier for
the thread that shares a core with another process, so a call slows down far more
than the load explains. The linear layers of a decode step of a few rows were measured
thread-count invariant on SmolLM2's shapes (up to 254 rows x tokens; beyond that oneDNN
blocks differently), so small steps may run on fewer threads. Prefills (hundreds of
tokens) always run on the configured thread count, the one the process started with
(``OMP_NUM_THREADS`` or all cores). One whole-call check still gave a different split of
the k samples (same texts, counts 4/4 instead of 7/1) with 1 decode thread instead of 2,
so the policy is an option (``LLMSource(adaptive_threads=True)``), off by default.
"""

from __future__ import annotations

import os
import time

# Largest rows x tokens of a forward pass run on the adaptive thread count (linear
# layers were measured thread-invariant up to 254 rows on this model's shapes).
INVARIANT_ROWS = 128


def _busy_ticks() -> int | None:
    """Busy clock ticks of all CPUs since boot (Linux ``/proc/stat``), or None."""
    try:
        with open("/proc/stat", encoding="ascii") as f:
            fields = f.readline().split()
    except OSError:
        return None
    if not fields or fields[0] != "cpu" or len(fields) < 8:
        return None
    user, nice, system, _idle, _iowait, irq, softirq = (int(x) for x in fields[1:8])
    steal = int(fields[8]) if len(fields) > 8 else 0
    return user + nice + system + irq + softirq + steal


class FreeCores:
    """Cores left by other processes, from /proc/stat and this process's CPU time.

    ``free()`` averages over the time since its previous call (at least ``min_window_s``;
    a shorter gap keeps the last estimate). Without /proc/stat every core counts as free.
    """

    def __init__(self, cores: int | None = None, min_window_s: float = 0.2) -> None:
        try:
            n = len(os.sched_getaffinity(0))
        except (AttributeError, OSError):
            n = os.cpu_count() or 1
        self.cores = max(1, int(cores or n))
        self.min_window_s = float(min_window_s)
        self._tick_s = 1.0 / os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 0.01
        self._last = self._sample()
        self._free = float(self.cores)

    def _sample(self) -> tuple[float, int | None, float]:
        return time.monotonic(), _busy_ticks(), time.process_time()

    def free(self) -> float:
        """Cores (fractional) not used by other processes recently."""
        now = self._sample()
        t0, busy0, own0 = self._last
        t1, busy1, own1 = now
        if busy0 is None or busy1 is None:
            return float(self.cores)
        if t1 - t0 < self.min_window_s:
            return self._free
        others = ((busy1 - busy0) * self._tick_s - (own1 - own0)) / (t1 - t0)
        self._last = now
        self._free = min(float(self.cores), max(0.0, self.cores - max(0.0, others)))
        return self._free


def decode_threads(configured: int, free_cores: float) -> int:
    """Threads for a small decode step: the configured count, at most the free cores."""
    return max(1, min(int(configured), int(free_cores + 0.25)))
