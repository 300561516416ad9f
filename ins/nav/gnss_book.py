"""What the navigator keeps of GNSS between filter batches, and the events a batch's GNSS
outcome gives: the last fused position, a loss of fixes, the current streak of gated fixes."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ins.nav import layout as L
from ins.nav.queue import POS
from ins.types import Innovation


@dataclass
class GnssBook:
    last_fused_t: float = math.nan  # time of the last fused position fix
    zupt_gnss_t: float = -math.inf  # time of the last GNSS velocity (ZUPT permission)
    fix_lost: bool = False  # "no fix fused for a while" announced
    rej_since: float = math.nan  # first of the current streak of gated position fixes
    rej_count: int = 0  # gated position fixes in that streak

    def account(self, m, row, forced: bool, last_fused: float, emit, innovations: list, gate3: float) -> None:
        """Innovations and events of one GNSS event the filter took."""
        ok = row[L.INN_OK]
        name = "gnss_pos" if m.kind == POS else "gnss_vel"
        if ok == L.INN_NOT_FINITE:
            emit(m.t_s, "fix_rejected", f"{name}: non-finite measurement or accuracy: not fused", "warning")
            return
        if ok == L.INN_TOO_OLD:
            return
        dz = row[L.INN_DZ:L.INN_DZ + 3]
        if forced:
            emit(m.t_s, "nis_gate", f"{m.t_s - self.rej_since:.1f} s of gated fixes: re-anchoring on GNSS "
                       f"(position disagreement {np.linalg.norm(dz):.1f} m)", "warning")
        if ok >= L.INN_GATED:
            accepted = bool(ok == L.INN_ACCEPTED)
            innovations.append(Innovation(float(m.t_s), name, dz.copy(), row[L.INN_S:L.INN_S + 3].copy(),
                                        float(row[L.INN_NIS]), accepted))
            if not accepted:
                emit(m.t_s, "nis_gate", f"{name} rejected: NIS {row[L.INN_NIS]:.1f} > gate {gate3:.1f} "
                           f"(innovation {np.linalg.norm(dz):.2f})", "warning")
                if m.kind == POS:
                    self.rej_count += 1
                    if not np.isfinite(self.rej_since):
                        self.rej_since = m.t_s
                return
        if m.kind == POS:
            self.rej_since, self.rej_count = math.nan, 0
            if self.fix_lost:
                emit(m.t_s, "fix_regained", f"GNSS fused again after {m.t_s - last_fused:.1f} s")
                self.fix_lost = False
