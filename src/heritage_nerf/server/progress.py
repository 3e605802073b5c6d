"""Fraction and ETA of a job and of its stage, from measured rates.

A stage reports ``(phase, done, total)`` as it works (the capture's ``features`` / ``matching`` /
``mapping``, the bake's ``visibility`` / ``textures``, the evaluation's views, the video's frames)
or, for training, its own fraction and ETA (the trainer's: by time when it has a budget).
:class:`StageClock` turns that into the stage's fraction and ETA: the current phase's remaining
time from its own measured rate (``elapsed × (total − done) / done``), the phases still to come
from their planned estimates, scaled by how the finished phases compared with theirs. Before
anything is measured the ETA is the plan's estimate, and without one it is unknown (None, never
NaN). The fraction is ``elapsed / (elapsed + remaining)``, so the bar and the ETA agree.

:func:`job_progress` does the same one level up: the job's remaining time is the current stage's
ETA plus the estimates of the stages after it; its fraction is spent / (spent + remaining).
"""

from __future__ import annotations

import math
import time


def finite(x) -> float | None:
    """``x`` as a float, or None for None / NaN / infinity (events never carry NaN)."""
    if x is None:
        return None
    try:
        x = float(x)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


class StageClock:
    """The running stage's fraction and ETA.

    Args:
        estimate: planned seconds of the whole stage, or None when unknown.
        phases: ``{phase: relative weight}`` in the order they run (the estimate is split by the
            weights); a phase not listed is added when it starts, with a small weight.
        now: clock (for tests).
    """

    def __init__(self, estimate: float | None = None, phases: dict[str, float] | None = None, now=time.monotonic):
        self.now = now
        self.t0 = now()
        self.estimate = finite(estimate)
        self.phases = dict(phases or {})
        self.order = list(self.phases)
        self.started: dict[str, float] = {}
        self.ended: dict[str, float] = {}
        self.current: str | None = None
        self.done_frac = 0.0  # of the current phase
        self.direct: tuple[float, float | None] | None = None  # training: (fraction, eta) as reported

    def elapsed(self) -> float:
        return self.now() - self.t0

    def _planned(self, phase: str) -> float | None:
        if self.estimate is None or not self.phases:
            return None
        return self.estimate * self.phases.get(phase, 0.0) / sum(self.phases.values())

    def phase(self, name: str, done: float, total: float) -> None:
        """The stage is in phase ``name``, ``done`` of ``total`` units through it."""
        t = self.now()
        if name != self.current:
            if self.current is not None:
                self.ended[self.current] = t
            if name not in self.phases:
                self.phases[name] = 0.05 * (sum(self.phases.values()) or 1.0)
                self.order.append(name)
            self.started.setdefault(name, t)
            self.current = name
        self.done_frac = max(0.0, min(1.0, done / total)) if total else 0.0

    def report(self, fraction: float, eta: float | None) -> None:
        """A stage that knows its own fraction and ETA (training)."""
        self.direct = (max(0.0, min(1.0, float(fraction))), finite(eta))

    def remaining(self) -> float | None:
        """Seconds left in the stage (None: unknown)."""
        if self.direct is not None:
            f, eta = self.direct
            if eta is not None:
                return max(0.0, eta)
            return self.elapsed() * (1 - f) / f if f > 0 else self.estimate
        if self.current is None:
            return self.estimate
        t = self.now()
        # calibration: measured / planned over the phases that have ended
        spent = sum(self.ended[p] - self.started[p] for p in self.ended)
        planned = [self._planned(p) for p in self.ended]
        k = spent / sum(planned) if planned and all(x is not None for x in planned) and sum(planned) > 0 else 1.0
        in_phase = t - self.started[self.current]
        if self.done_frac > 0:
            left = in_phase * (1 - self.done_frac) / self.done_frac
        else:
            p = self._planned(self.current)
            left = None if p is None else max(0.0, p * k - in_phase)
        later = self.order[self.order.index(self.current) + 1:]
        for p in later:
            pl = self._planned(p)
            if pl is not None:
                pl *= k
            elif self.done_frac > 0:  # no plan: in proportion to the current phase's projected length
                pl = in_phase / self.done_frac * self.phases[p] / max(1e-9, self.phases[self.current])
            left = None if left is None or pl is None else left + pl
        return left

    def fraction(self) -> float:
        if self.direct is not None:
            return self.direct[0]
        rem = self.remaining()
        if rem is None:
            if self.current is None:
                return 0.0
            done = sum(self.phases[p] for p in self.order[: self.order.index(self.current)])
            return (done + self.phases[self.current] * self.done_frac) / sum(self.phases.values())
        el = self.elapsed()
        return el / (el + rem) if el + rem > 0 else 0.0


def job_progress(stages: list[str], current: str | None, clock: StageClock | None, spent: dict[str, float],
                 estimates: dict[str, float | None]) -> dict:
    """The job's ``{"fraction", "eta", "stages": [...]}`` from the stages' seconds so far.

    ``stages``: the job's stage names in order; ``current``: the running one (None: finished);
    ``spent``: seconds of the stages that finished; ``estimates``: planned seconds of each stage
    (None: unknown, which makes the job's ETA unknown until that stage starts).
    """
    rows, remaining, elapsed = [], 0.0, 0.0
    known = True
    after = False
    for name in stages:
        if name in spent:
            rows.append({"name": name, "state": "done", "seconds": round(spent[name], 1)})
            elapsed += spent[name]
        elif name == current and clock is not None:
            rem = clock.remaining()
            el = clock.elapsed()
            elapsed += el
            if rem is None:
                known = False
            else:
                remaining += rem
            rows.append({"name": name, "state": "running", "seconds": round(el, 1),
                         "eta": None if rem is None else round(rem, 1)})
            after = True
        else:
            est = finite(estimates.get(name))
            if est is None:
                known = False
            else:
                remaining += est
            rows.append({"name": name, "state": "pending", "estimate": None if est is None else round(est, 1)})
    if current is None and not after:
        return {"fraction": 1.0, "eta": 0.0, "stages": rows}
    fraction = elapsed / (elapsed + remaining) if known and elapsed + remaining > 0 else None
    if fraction is None:  # unknown: count finished stages
        fraction = len(spent) / max(1, len(stages))
    return {"fraction": round(min(1.0, fraction), 4), "eta": round(remaining, 1) if known else None, "stages": rows}
