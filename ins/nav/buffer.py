"""The held IMU samples: body-frame samples waiting for late fixes, their rest flags, and a short
history of processed ones for the rest detector's window."""
from __future__ import annotations

import numpy as np

from ins.nav.kernel_args import Samples


class SampleBuffer:
    """Samples not yet run through the filter, oldest first. ``rest`` (ZUPT) and ``still``
    (alignment) flags are final for the first ``n_ready`` samples only (their centred detector
    window is complete)."""

    def __init__(self) -> None:
        self.t = np.zeros(0)
        self.dt = np.zeros(0)
        self.w = np.zeros((0, 3))
        self.f = np.zeros((0, 3))
        self.rest = np.zeros(0, dtype=bool)
        self.still = np.zeros(0, dtype=bool)
        self.n_ready = 0
        self._hist_w = np.zeros((0, 3))
        self._hist_f = np.zeros((0, 3))
        self._hist_parts: list = []

    def __len__(self) -> int:
        return len(self.t)

    def append(self, t, dt, w, f) -> None:
        self.t = np.r_[self.t, t]
        self.dt = np.r_[self.dt, dt]
        self.w = np.vstack([self.w, w])
        self.f = np.vstack([self.f, f])
        self.rest = np.r_[self.rest, np.zeros(len(t), dtype=bool)]
        self.still = np.r_[self.still, np.zeros(len(t), dtype=bool)]

    def consume(self, k: int) -> None:
        """Drop the first k samples (processed); keep them as detector history."""
        if k <= 0:
            return
        self._hist_parts.append((self.w[:k], self.f[:k]))
        self.t, self.dt = self.t[k:], self.dt[k:]
        self.w, self.f, self.rest, self.still = self.w[k:], self.f[k:], self.rest[k:], self.still[k:]
        self.n_ready = max(self.n_ready - k, 0)

    def history(self, need: int):
        """The last ``need`` processed samples (body rates, specific forces)."""
        if self._hist_parts:
            w = np.vstack([self._hist_w] + [p[0] for p in self._hist_parts])
            f = np.vstack([self._hist_f] + [p[1] for p in self._hist_parts])
            self._hist_w, self._hist_f = w[-need:], f[-need:]
            self._hist_parts = []
        return self._hist_w, self._hist_f

    def samples(self) -> Samples:
        return Samples(self.t, self.dt, self.w, self.f, self.rest)

    def ready_until(self) -> float:
        """Time of the last sample whose rest flag is final (−∞: none)."""
        return float(self.t[self.n_ready - 1]) if self.n_ready > 0 else -np.inf

    def end_at_or_before(self, t: float) -> float:
        """End time of the last held sample that ends by ``t`` (−∞: none does)."""
        k = int(np.searchsorted(self.t, t, side="right"))
        return float(self.t[k - 1]) if k > 0 else -np.inf

    def mean_specific_force(self, t: float, half_window_s: float):
        """The mean body specific force of the held samples within ``half_window_s`` of t (one
        sample's is road vibration), or None without any."""
        k = (self.t > t - half_window_s) & (self.t <= t + half_window_s)
        return np.mean(self.f[k], axis=0) if np.any(k) else None

    def median_dt(self) -> float:
        pos = self.dt[self.dt > 0]
        return float(np.median(pos)) if len(pos) else 0.01
