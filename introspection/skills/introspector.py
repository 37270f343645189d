"""The online introspector: skill identity and anomaly flag at every control tick.

Constant work per tick: one forward step per skill model and kept sample when a block of ticks
completes, nothing else in between. It reproduces the library's offline curves (`SkillLibrary.curves`)
to rounding error, since both follow the same feature rules and the same forward recursion.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from introspection.evaluation.metrics import sigma_past_end
from introspection.hmm.kernels import forward_step, lse
from introspection.skills.anomaly_kinds import alarm_key
from introspection.skills.library import SkillLibrary
from introspection.skills.scorer import outlier_excess
from introspection.skills.signals import TickFeatures, decimation


@dataclass(slots=True)
class Verdict:
    """What the introspector says after a tick.

    skill: the skill the executor is running; t: model frames since it started; loglik: the
    cumulative log-likelihood of those frames under every skill model; identified: the model with
    the largest, each frame's evidence against a model capped at the library's
    `frame_evidence_cap` nats behind that frame's best (`evaluation.metrics.capped_evidence`);
    confidence: its posterior probability over the library's skills from that capped evidence
    (uniform prior);
    expected and threshold: mu(t) and mu(t) - k sigma(t) of the running skill, c(t) its cumulative
    log-likelihood; score: the frame score z(t), the larger of (mu(t) - c(t)) / sigma(t) and,
    with the library's window, the window score (wmu(t) - (c(t) - c(t - W))) / wsigma(t);
    limit: the running skill's threshold k, the line score must cross (`Introspector.k`);
    anomaly: past the model order, score above the skill's threshold k, or overtime (so c(t) may
    be above the threshold line on an anomalous frame); skipped: the block of ticks this tick
    completes held no tick whose wrench (and pose, for a `-pose` library) was all finite, and was
    left out; fresh: the models advanced on this tick; overtime: the skill has run longer
    than `overtime` times its longest training segment.
    After `mark_alarm()`, with anomaly kinds in the library, the verdict that decides the alarm's
    kind carries kind (a learned kind or "unknown"), kind_posterior (over the known kinds and
    "unknown") and kind_t (the frames since the skill start at the decision); kind_pending: an
    alarm awaits its kind.
    """

    skill: str
    t: int
    loglik: dict
    identified: str | None
    confidence: float
    expected: float
    threshold: float
    score: float
    anomaly: bool
    skipped: bool = False
    fresh: bool = False
    overtime: bool = False
    kind: str | None = None
    kind_posterior: dict | None = None
    kind_t: int | None = None
    kind_pending: bool = False
    limit: float = math.nan


@njit(cache=True)
def _forward_filters(x, W, row0, lognorm, log_pi0, log_Pi, n_states, pairs, lo, hi, la, cum, first,
                     log_keep, log_out):
    """Advance the (model, sample) filters pairs[lo:hi] by one frame x = [psi; y], updating la
    and cum in place.

    W: (R, p) the whitening rows of every reachable state of every sample, stacked in the order
    of `pairs`; row0[m, s]: where sample s of model m begins in W (its states' d rows follow one
    another), so the filters of a range own one block of rows: one matrix-vector product.
    log_keep[m], log_out[m]: model m's outlier contamination at this frame
    (`SkillScorer.outlier_log_density`).
    """
    L = lognorm.shape[2]
    d = W.shape[0] // max(1, n_states.sum())
    m0, s0 = pairs[lo, 0], pairs[lo, 1]
    m1, s1 = pairs[hi - 1, 0], pairs[hi - 1, 1]
    start = row0[m0, s0]
    r = np.dot(W[start:row0[m1, s1] + n_states[m1, s1] * d], x)
    ll = np.empty(L)
    nxt = np.empty(L)
    for f in range(lo, hi):
        m, s = pairs[f, 0], pairs[f, 1]
        n = n_states[m, s]
        base = row0[m, s] - start
        for k in range(n):
            acc = 0.0
            for i in range(base + k * d, base + (k + 1) * d):
                acc += r[i] * r[i]
            ll[k] = lognorm[m, s, k] - 0.5 * acc
        cum[m, s] += forward_step(la[m, s], log_pi0[m, s], log_Pi[m, s], ll, n, first, nxt,
                                  log_keep[m], log_out[m])


@njit(cache=True)
def _mixtures(cum, n_samples):
    """Each model's posterior predictive: log of the mean of its samples' likelihoods."""
    M = cum.shape[0]
    out = np.empty(M)
    for m in range(M):
        out[m] = lse(cum[m, :n_samples[m]]) - math.log(n_samples[m])
    return out


# The tick that advances a frame's last filters also builds its verdict, which the plugin then
# records: about half a chunk of filter work (measured), so that tick gets half the filters.
_PUBLISH_SHARE = 0.5


def _balanced_chunks(states: np.ndarray, d: int, p: int, parts: int, last_share: float = 1.0) -> list[int]:
    """Boundaries 0 = b_0 <= ... <= b_parts = n cutting the n filters (in order) into `parts`
    runs, the last holding at most `last_share` of what each other may, with the largest capacity
    as small as it can be (work per filter: its states' whitening products and transition sums);
    found by bisection on the capacity, filling runs greedily from the front."""
    work = (np.asarray(states) * (d * p + np.asarray(states))).tolist()

    def cuts(capacity):
        bounds, load = [0], 0
        for i, w in enumerate(work):
            if len(bounds) < parts and load + w > capacity and load > 0:
                bounds.append(i)
                load = 0
            load += w
        # fewer runs than parts: the last part stays empty
        return bounds, len(bounds) < parts or load <= last_share * capacity

    lo, hi = max(work, default=0), int(np.ceil(sum(work) / last_share))
    while lo < hi:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if cuts(mid)[1] else (mid + 1, hi)
    bounds = cuts(lo)[0]
    return bounds + [len(work)] * (parts + 1 - len(bounds))


def _expected_at(mu: list, sigma: list, slope: float, slope_sd: float, t: int) -> tuple[float, float]:
    """mu and sigma after t frames (frame index t - 1), extrapolated as ExpectedCurve.extended does."""
    if t == 0:
        return 0.0, 1.0
    n = len(mu)
    if t <= n:
        return mu[t - 1], sigma[t - 1]
    return mu[-1] + slope * (t - n), float(sigma_past_end(sigma[-1], n, slope_sd, t - n))


class Introspector:
    """Per-tick skill identification and anomaly detection with a `SkillLibrary`.

    `reset(skill)` when the executor starts a skill, then `update(row, skill)` at every tick with
    the 12 raw values fx fy fz mx my mz x y z roll pitch yaw (a row of another shape raises
    ValueError; a wrench-only library also takes the 6 of the wrench). A frame is anomalous when its score
    (mu(t) - c(t)) / sigma(t) exceeds the library's calibrated threshold for the running skill
    (`k`, the threshold of the skill running since the last `reset`; `k=` overrides it, which
    voids the calibration's false-alarm bound); `consecutive` is the number of anomalous frames in
    a row the calibration was made for (the plugin raises an anomaly then). `rate_hz` is the tick
    rate: it must be the rate the library was trained at (another rate changes the closed loop
    and the signals, and the models would read that as an anomaly: record at the robot's rate).

    With `spread` (the default where a model frame spans several ticks) the forward steps of a
    completed block are shared out over the ticks of the next block, in chunks of about equal
    work (a model's samples may keep 2 states or 16), so no tick carries them all:
    a frame's verdict then arrives one block later (5 ms at 1 kHz with the default 200 Hz model
    rate), with the same numbers. `flush()` finishes a pending frame at once.

    Anomaly kinds (`library.kinds`, see `skills.anomaly_kinds`): `mark_alarm()` when an anomaly is
    raised on the latest verdict; the kind is decided from the window of frames around it, the
    kinds' `hold_s` later (at once with no hold, and at `flush()` or the segment's end if it comes
    first), and the deciding verdict carries it.
    """

    def __init__(self, library: SkillLibrary, k: float | None = None, rate_hz: float | None = None,
                 spread: bool | None = None):
        if not isinstance(library, SkillLibrary):
            raise TypeError(f"Introspector takes a SkillLibrary, got {type(library).__name__}"
                            + (": load a folder with SkillLibrary.load(folder)" if isinstance(library, (str, Path)) else ""))
        if k is not None and not math.isfinite(k):
            raise ValueError(f"Introspector: k must be a finite frame score, got {k!r} (None: the library's thresholds)")
        if not library.skills:
            raise ValueError("the skill library holds no skill")
        self.library = library
        # the running skill's threshold (`k`, when given, for every skill)
        self._k_by_skill = {n: float(library.threshold_for(n) if k is None else k) for n in library.skills}
        self.k = float(library.threshold if k is None else k)
        self.consecutive = library.consecutive
        self.rate_hz = float(library.rate_hz if rate_hz is None else rate_hz)
        self.q = decimation(self.rate_hz, library.settings.model_rate_hz)
        if abs(self.rate_hz - library.rate_hz) > 1e-9 * library.rate_hz:
            raise ValueError(f"tick rate {self.rate_hz:g} Hz: the library was trained on trials recorded "
                             f"at {library.rate_hz:g} Hz; record nominal trials at {self.rate_hz:g} Hz "
                             "through this robot's signal path and train on them")
        self.names = list(library.skills)
        self.order = library.config.lag
        scorers = [library.skills[n].scorer for n in self.names]
        M, S, L = len(scorers), max(len(s) for s in scorers), max(s.W.shape[1] for s in scorers)
        d, p = scorers[0].W.shape[2:]
        self.lognorm = np.zeros((M, S, L))
        self.log_pi0 = np.full((M, S, L), -np.inf)
        self.log_Pi = np.full((M, S, L, L), -np.inf)
        self.n_states = np.zeros((M, S), dtype=np.int64)
        self.n_samples = np.array([len(s) for s in scorers], dtype=np.int64)
        self.log_keep, self.log_out = (np.array(c) for c in zip(*(sc.contamination for sc in scorers)))
        # the outlier density's tails: each frame's log_out is its value in the box less the
        # frame's distance outside it over the model's tail scale (`scorer.outlier_excess`)
        tails = np.array([sc.outlier_tail for sc in scorers], dtype=float)
        self._inverse_tails = np.divide(1.0, tails, out=np.zeros_like(tails), where=tails > 0)
        self._tailed = bool(tails.any())   # libraries saved before the tails skip it per tick
        for m, sc in enumerate(scorers):
            n, l = sc.W.shape[:2]
            self.lognorm[m, :n, :l] = sc.lognorm
            self.log_pi0[m, :n, :l] = sc.log_pi0
            self.log_Pi[m, :n, :l, :l] = sc.log_Pi
            # reachable states are packed first; trailing ones cannot be entered
            reach = np.isfinite(sc.log_pi0) | np.isfinite(sc.log_Pi).any(axis=1)
            self.n_states[m, :n] = [np.flatnonzero(r).max() + 1 for r in reach]
        rows = [sc.W[s, :self.n_states[m, s]].reshape(-1, p)
                for m, sc in enumerate(scorers) for s in range(len(sc))]
        self.W = np.ascontiguousarray(np.vstack(rows))
        self.row0 = np.zeros((M, S), dtype=np.int64)
        self.row0[self.n_states > 0] = np.cumsum([0] + [len(r) for r in rows[:-1]])
        self.pairs = np.array([(m, s) for m, sc in enumerate(scorers) for s in range(len(sc))], dtype=np.int64)
        self.spread = self.q > 1 if spread is None else bool(spread)
        self.chunks = _balanced_chunks(self.n_states[self.pairs[:, 0], self.pairs[:, 1]], d, p,
                                       self.q if self.spread else 1, _PUBLISH_SHARE)
        self.features = TickFeatures(self.rate_hz, self.q, library.config.with_pose, library.standardizer,
                                     library.settings.relative_pose)
        self.expected = {n: library.skills[n].expected for n in self.names}
        # mu(t), sigma(t) (and the window's) as Python floats, read once a frame
        self._expected_lists = {n: (e.mu.tolist(), e.sigma.tolist(), float(e.slope), float(e.slope_sd))
                                for n, e in self.expected.items()}
        self._window_lists = {n: (e.window, e.wmu.tolist(), e.wsigma.tolist()) if e.window else (0, None, None)
                              for n, e in self.expected.items()}
        self._cap = library.settings.frame_evidence_cap
        factor = library.settings.overtime
        self.max_frames = {n: factor * len(e.mu) if factor > 0 else np.inf for n, e in self.expected.items()}
        self.kinds = library.kinds if library.kinds is not None and library.kinds.models else None
        width = self.kinds.lead + self.kinds.hold + 1 if self.kinds is not None else 1
        self._ring = np.zeros((width, len(library.standardizer.mean)))
        self._warm_up()
        self.skill: str | None = None
        self.verdict: Verdict | None = None

    def _warm_up(self) -> None:
        """Run the per-tick kernels on a few throwaway frames, so that loading them from numba's
        cache (about 0.2 s) or compiling them (over a second on a first run) stalls the
        constructor, not the first ticks of a control loop."""
        self.reset(self.names[0])
        row = np.zeros(12)
        for _ in range((self.order + 3) * self.q):
            self.update(row)
        self.flush()

    def _check_skill(self, skill: str) -> str:
        if skill not in self.library.skills:
            raise ValueError(f"unknown skill {skill!r}; the library has {', '.join(self.names)}")
        return skill

    def reset(self, skill: str) -> None:
        """A new skill segment starts: filters and features begin afresh (a frame still pending
        from the previous segment is dropped; `flush()` first to have its verdict)."""
        self.skill = self._check_skill(skill)
        self.k = self._k_by_skill[skill]
        self._mu, self._sigma, self._slope, self._slope_sd = self._expected_lists[skill]
        self._window, self._wmu, self._wsigma = self._window_lists[skill]
        # the running skill's cumulative log-likelihood of the last `window` frames, by frame t % W
        self._past = [0.0] * max(self._window, 1)
        self._wscore = -math.inf
        self.features.reset()
        self._la = np.zeros(self.log_pi0.shape)
        self._cum = np.zeros(self.n_states.shape)
        # the regression input [y(t-1) .. y(t-r); y(t)] (VAR) or [1; y(t)] (Gaussian), shifted in place
        d = self.library.standardizer.mean.shape[0]
        self._x = np.zeros(d * (self.order + 1) if self.order else d + 1)
        if not self.order:
            self._x[0] = 1.0
        self._pending = None    # (input, first) of a frame whose filters are still advancing
        self._done = 0          # chunks of filters advanced for the pending frame
        self._frames = 0        # frames taken in; the verdicts' t counts the finished ones
        self._finished = 0
        self._mix = [0.0] * len(self.names)
        self._evidence = self._mix    # the capped cumulative evidence identification reads
        self._alarm = None      # frame index of an alarm whose kind is not decided yet
        self._decided = None    # the kind decision of this segment's alarm, on its verdict
        self.verdict = self._idle = self._verdict(fresh=False, skipped=False)

    def update(self, row, skill: str | None = None) -> Verdict:
        """One tick. `skill` (if given) must be the running skill; a change of skill resets."""
        if skill is not None and skill != self.skill:
            self.reset(skill)
        elif self.skill is None:
            raise RuntimeError("call reset(skill) before the first update")
        f = self.features.push(row)
        published = None
        if f is not None and self._pending is not None:
            published = self._advance(everything=True)   # the previous frame finishes first
        if f is self.features.missing:
            skipped = self._verdict(fresh=False, skipped=True)
            self._idle = skipped
            if published is None:
                self.verdict = skipped
            return published or skipped
        if f is not None:
            self._take(f)
            if self._pending is None:                     # a conditioned-on frame: no filter moves
                published = self._publish()
        if self._pending is not None:
            published = self._advance() or published
        return published or self._idle

    def flush(self) -> Verdict | None:
        """Finish the pending frame (and the kind of a pending alarm) now; returns the latest
        verdict. Before the first `reset` nothing is pending and there is no verdict: None."""
        if self.skill is None:
            return None
        if self._pending is not None:
            self._advance(everything=True)
        if self._alarm is not None:
            self._decide_kind()
            self.verdict = self._verdict(fresh=False, skipped=False)
        return self.verdict

    def mark_alarm(self) -> Verdict | None:
        """An anomaly was raised on the latest verdict: decide its kind from the window around
        that frame. Returns the verdict carrying the kind if it is decided at once (no hold), else
        None (a later verdict carries it; meanwhile verdicts say kind_pending). Without kind
        models or before the first `reset`, does nothing and returns None."""
        if self.kinds is None or self.skill is None or self._alarm is not None or self._decided is not None:
            return None
        self._alarm = max(self._finished - 1, 0)
        self._idle.kind_pending = True
        if self.kinds.hold == 0:
            self._decide_kind()
            self.verdict = self._verdict(fresh=False, skipped=False)
            return self.verdict
        return None

    def _decide_kind(self) -> None:
        """Classify the window of the pending alarm: frames alarm + 1 - lead .. the latest finished."""
        a, last = self._alarm, self._finished - 1
        first = max(0, a + 1 - self.kinds.lead)
        n = len(self._ring)
        window = self._ring[[i % n for i in range(first, last + 1)]] if last >= first else self._ring[:0]
        where = alarm_key(self.skill, a + 1 > self.max_frames[self.skill])   # the alarm's skill and cause
        self._decided = (self.kinds.classify(window, where), self._finished)
        self._alarm = None

    def _take(self, f: np.ndarray) -> None:
        self._ring[self._frames % len(self._ring)] = f   # the latest frames, for a kind's window
        self._frames += 1
        x, d, r = self._x, len(f), self.order
        # a new input each frame (the pending one is read while the next block fills): the
        # previous frame becomes lag 1, older lags move right
        x = self._x = np.concatenate((x[r * d:], x[:(r - 1) * d], f)) if r else np.concatenate((x[:1], f))
        if self._frames > r:
            # the frame's distance outside the box
            outside = float(outlier_excess(f, 1.0)) if self._tailed else 0.0
            log_out = self.log_out - outside * self._inverse_tails if outside else self.log_out
            self._pending = (x, self._frames == r + 1, log_out)
            self._done = 0

    def _advance(self, everything: bool = False) -> Verdict | None:
        """Advance the next chunk of filters of the pending frame (all that remain with
        `everything`); its verdict once all have moved."""
        x, first, log_out = self._pending
        lo = self.chunks[self._done]
        self._done = len(self.chunks) - 1 if everything else self._done + 1
        hi = self.chunks[self._done]
        if hi > lo:
            _forward_filters(x, self.W, self.row0, self.lognorm, self.log_pi0, self.log_Pi,
                             self.n_states, self.pairs, lo, hi, self._la, self._cum, first,
                             self.log_keep, log_out)
        if self._done < len(self.chunks) - 1:
            return None
        self._pending = None
        mix = _mixtures(self._cum, self.n_samples).tolist()
        if self._cap:
            steps = [new - old for new, old in zip(mix, self._mix)]
            floor = max(steps) - self._cap
            self._evidence = [e + max(s, floor) for e, s in zip(self._evidence, steps)]
        else:
            self._evidence = mix
        self._mix = mix
        return self._publish()

    def _publish(self) -> Verdict:
        self._finished += 1
        if self._alarm is not None and self._finished - 1 >= self._alarm + self.kinds.hold:
            self._decide_kind()
        v = self.verdict = self._verdict(fresh=True, skipped=False)
        self._idle = Verdict(v.skill, v.t, v.loglik, v.identified, v.confidence, v.expected,
                             v.threshold, v.score, v.anomaly, False, False, v.overtime,
                             kind_pending=v.kind_pending, limit=v.limit)
        return v

    def _verdict(self, fresh: bool, skipped: bool) -> Verdict:
        t, mix, evidence = self._finished, self._mix, self._evidence
        loglik = dict(zip(self.names, mix))
        if t > self.order:
            top = max(evidence)
            identified = self.names[evidence.index(top)]
            confidence = 1.0 / sum([math.exp(e - top) for e in evidence])
        else:
            identified, confidence = None, 1.0 / len(self.names)
        mu, sigma = _expected_at(self._mu, self._sigma, self._slope, self._slope_sd, t)
        c = loglik[self.skill]
        score = (mu - c) / sigma
        if self._window and t:
            if fresh:   # a frame's windowed score, once: its slot then holds this frame's c
                slot, i = t % self._window, min(t, len(self._wmu)) - 1
                self._wscore = (self._wmu[i] - (c - self._past[slot])) / self._wsigma[i]
                self._past[slot] = c
            score = max(score, self._wscore)
        overtime = t > self.max_frames[self.skill]
        v = Verdict(self.skill, t, loglik, identified, confidence, mu, mu - self.k * sigma, score,
                    bool((t > self.order and score > self.k) or overtime), skipped, fresh, overtime,
                    kind_pending=self._alarm is not None, limit=self.k)
        if self._decided is not None and self._decided[1] == t:   # the verdict that decides the kind
            decision = self._decided[0]
            v.kind, v.kind_posterior, v.kind_t = decision.kind, decision.posterior, t
        return v
