"""A continuous measure for locating grazing points: :class:`_GrazeGap` (used by the bisection of
:meth:`~pwlreduce.branches._continuer._Continuer.locate`)."""

from __future__ import annotations

import numpy as np


class _GrazeGap:
    """Where a grazing lies between two points, from the side with more crossings of the surface
    whose count changes: the two crossings that merge at the grazing are ~√(distance) apart in
    time, so their gap² is about linear in arclength; its secant root (from the last two points
    there) proposes the next bisection point, just beyond it, or just short of it after a point
    beyond (so that the bracket closes from both ends)."""

    def __init__(self, sig_a, sig_b, k: int):
        diff = [j for j, (x, y) in enumerate(zip(sig_a, sig_b)) if x != y]
        self.j = diff[0] if diff else -1
        self.more = max(sig_a[self.j], sig_b[self.j]) if diff else 0
        self.more_is_lo = bool(diff) and sig_a[self.j] > sig_b[self.j]  # the side of a (σ = 0)
        self.k = k
        self.samples: list[tuple[float, float]] = []  # (σ, gap²) on the side with more crossings

    def add(self, sigma: float, res, same: bool) -> None:
        if self.j < 0 or same != self.more_is_lo:
            return
        tj = np.sort(res.event_times[res.event_surfaces == self.j])
        if tj.size != self.more or tj.size < 2:
            return
        period = res.run.t_end if res.run is not None else np.nan
        gap = float(np.min(np.diff(np.append(tj, tj[0] + period))))
        if np.isfinite(gap):
            self.samples.append((float(sigma), gap * gap))

    def next(self, side: int, shift: float, default: float) -> float:
        """The next point: ``side`` is −1 after a point on a's side, +1 after one on b's."""
        if len(self.samples) < 2:
            return default
        (s1, g1), (s2, g2) = self.samples[-2:]
        if g1 == g2:
            return default
        root = s2 - g2 * (s2 - s1) / (g2 - g1)
        toward_fewer = 1.0 if self.more_is_lo else -1.0
        last_on_more = (side == -1) == self.more_is_lo
        return root + (toward_fewer if last_on_more else -toward_fewer) * shift
