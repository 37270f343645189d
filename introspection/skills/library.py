"""The skill library: one model per skill, its expected curve and threshold, saved to a folder."""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import warnings
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from atomic_io import atomic_write, write_text
from introspection.datasets.trial import checked_trials, not_nominal, refuse_implausible
from introspection.evaluation.metrics import ExpectedCurve, anomaly_score_curve
from introspection.features import Standardizer
from introspection.skills.anomaly_kinds import AnomalyKinds
from introspection.parallel import Job, run_jobs
from introspection.skills.calibration import Calibration, segment_statistic
from introspection.skills.config import ModelConfig, TrainingSettings, get_config
from introspection.skills.library_fields import (conditions, feature_floor, mapping, model_arrays, names,
                                                 positive_number, read_field)
from introspection.skills.scorer import SkillScorer
from introspection.skills.signals import decimation, missing_samples, pose_missing, raw_features
from introspection.skills.training import (calibration_scores, expected_from, feature_noise, fold_plan,
                                           run_fold)
from introspection.skills.training_data_checks import warn_of_constant_channels, warn_of_scale_setting_samples
from introspection.skills.training_skills import training_skills, unmodelled_skills

FORMAT = "introspection-skill-library/1"


@dataclass
class ChainPlan:
    """The chains a library's training runs: per skill the final chain and its inner-fold chains
    as (skill, held-out segment indices, seed), the jobs that run them and their costs."""

    segments: dict[str, list[np.ndarray]]   # standardised, per skill
    owners: dict[str, list[int]]            # per skill, the trial index of each segment
    trial_names: list[str]
    chains: list[tuple[str, tuple[int, ...], int]]
    jobs: list[Job]
    costs: list[int]                        # per job, about the frames its chain models


@dataclass
class SkillModel:
    """A skill's scorer, the expected curve mu(t), sigma(t) of its held-out training curves,
    and facts about its training (frames, segments, seconds, states used, in_sample)."""

    scorer: SkillScorer
    expected: ExpectedCurve
    info: dict = field(default_factory=dict)


def _seed(base: int, skill: str, fold: int) -> int:
    """A seed per (skill, fold) job, fixed by the library seed: parallel runs equal serial ones.
    fold 0 is the final model, fold f > 0 the f-th inner fold, -1 the fold assignment."""
    return int(np.random.SeedSequence([base, zlib.crc32(skill.encode()), fold + 1]).generate_state(1)[0])


def _rate(trials) -> float:
    rates = sorted({float(t.rate_hz) for t in trials})
    if len(rates) != 1:
        raise ValueError(f"trials recorded at different rates {rates}: resample them to one rate first "
                         "(trials read from ROS bags: give their nominal rate, --rate HZ)")
    return rates[0]


def recording_conditions(trials) -> dict:
    """What the training trials were recorded through: rate, sensor driver(s) and arm driver(s)
    (a trial's meta "driver" and "arm"; "unknown" where a recording does not say, as HIRO's)."""
    drivers = sorted({str((t.meta or {}).get("driver", "unknown")) for t in trials})
    arms = sorted({str((t.meta or {}).get("arm", "unknown")) for t in trials})
    return {"rate_hz": _rate(trials), "drivers": drivers, "arms": arms}


def trial_digest(trial) -> str:
    """A fingerprint of a recording (its wrench samples and rate): what `calibrate_on` compares
    to tell a training trial under another name or folder."""
    h = hashlib.sha256(np.ascontiguousarray(trial.wrench, dtype=float).tobytes())
    h.update(repr(float(trial.rate_hz)).encode())
    return h.hexdigest()[:16]


def _trial_names(trials) -> list[str]:
    """Trial names, made unique by their position where two trials share one."""
    names = [t.name for t in trials]
    return [n if names.count(n) == 1 else f"{n}#{i}" for i, n in enumerate(names)]


class SkillLibrary:
    """Skill models of one configuration over shared, standardised features.

    One standardisation (fitted on all training segments) serves every skill, so that the
    models' log-likelihoods of the same frames are comparable densities. `calibration` holds the
    operating point (threshold on the frame score, frames in a row, the false-alarm bound);
    `conditions` what the training trials were recorded through (rate, sensor drivers); `kinds`
    the anomaly kinds learned from labelled anomalous trials (None until one is added);
    `trained_on` the digests of the trials its skill models were trained on (`trial_digest`).
    """

    def __init__(self, config: ModelConfig, settings: TrainingSettings, standardizer: Standardizer,
                 rate_hz: float, skills: dict[str, SkillModel] | None = None,
                 calibration: Calibration | None = None, conditions: dict | None = None,
                 noise_floor: np.ndarray | None = None, kinds: AnomalyKinds | None = None,
                 trained_on: list[str] | None = None):
        self.config, self.settings, self.standardizer = config, settings, standardizer
        self.rate_hz = float(rate_hz)
        self.q = decimation(self.rate_hz, settings.model_rate_hz)
        self.skills: dict[str, SkillModel] = dict(skills or {})
        self.calibration = calibration or Calibration("paper", settings.k, settings.consecutive)
        self.conditions = dict(conditions or {"rate_hz": self.rate_hz, "drivers": ["unknown"]})
        self.noise_floor = noise_floor
        self.kinds = kinds
        self.trained_on = list(trained_on or [])

    @property
    def scoring_floor(self) -> np.ndarray | None:
        """Per standardised feature, the sd every skill state's residual covariance is widened by
        when scoring: the noise floor raised to the resolution (`TrainingSettings`); None when
        both are off."""
        floor = np.maximum(0.0 if self.noise_floor is None else self.noise_floor, self.settings.resolution)
        return floor if (floor > 0).any() else None

    @property
    def threshold(self) -> float:
        """The frame score z(t) above which a frame is anomalous, at the library's operating point
        (with skill groups, the largest of their thresholds: `threshold_for`)."""
        return self.calibration.threshold

    def threshold_for(self, skill: str) -> float:
        """The frame score above which a frame of `skill` is anomalous."""
        if skill not in self.skills:
            raise ValueError(f"unknown skill {skill!r}; the library has {', '.join(self.skills)}")
        return self.calibration.threshold_for(skill)

    @property
    def consecutive(self) -> int:
        return self.calibration.consecutive

    @property
    def window(self) -> int:
        """The window of the windowed frame score, in model frames (0: none)."""
        return int(round(self.settings.window_s * self.rate_hz / self.q))

    # ------------------------------------------------------------------ features
    def raw_segments(self, trials, skill: str, owners: list | None = None) -> list[np.ndarray]:
        """Unstandardised feature rows of every segment of `skill` in `trials` (missing rows
        removed); `owners`, if given, gets the index of each segment's trial."""
        out = []
        for index, trial in enumerate(trials):
            if float(trial.rate_hz) != self.rate_hz:
                raise ValueError(f"trial {trial.name!r}: rate {trial.rate_hz} Hz, the library's is {self.rate_hz} Hz")
            for seg in trial.skills:
                if seg.name != skill or seg.end - seg.start < self.q * (self.config.lag + 2):
                    continue
                sl = slice(seg.start, seg.end)
                pose = trial.pose[sl] if self.config.with_pose else None
                if pose is not None and pose_missing(pose):
                    raise ValueError(f"trial {trial.name!r}: no pose recorded in skill {seg.name!r}, "
                                     f"configuration {self.config.name} needs it")
                refuse_implausible(trial, seg, pose is not None)
                x = raw_features(trial.wrench[sl], pose, self.rate_hz, self.q, self.config.with_pose,
                                 self.settings.relative_pose)
                rows = x[np.isfinite(x).all(axis=1)]
                if len(rows) < self.config.lag + 2:
                    what = "wrench and pose" if pose is not None else "wrench"
                    raise ValueError(f"trial {trial.name!r}: skill {seg.name!r} (samples {seg.start} to {seg.end}) "
                                     f"has {len(rows)} model frames with a finite {what}, a model needs "
                                     f"{self.config.lag + 2}: {missing_samples(trial.wrench[sl], pose)}; "
                                     "leave the trial out")
                out.append(rows)
                if owners is not None:
                    owners.append(index)
        return out

    def segment_features(self, wrench, pose=None) -> np.ndarray:
        """Standardised model features of one segment of raw signals (missing rows removed)."""
        x = raw_features(np.asarray(wrench, float), None if pose is None else np.asarray(pose, float),
                         self.rate_hz, self.q, self.config.with_pose, self.settings.relative_pose)
        x = x[np.isfinite(x).all(axis=1)]
        return self.standardizer.transform(x)

    def curves(self, wrench, pose=None, outliers: bool = True) -> dict[str, np.ndarray]:
        """Cumulative log-likelihood of one segment under every skill model (`outliers=False`:
        without the outlier component of the emissions, see `SkillScorer`)."""
        y = self.segment_features(wrench, pose)
        if outliers:
            return {name: m.scorer.cumulative(y) for name, m in self.skills.items()}
        return {name: dataclasses.replace(m.scorer, outlier_rate=0.0).cumulative(y) for name, m in self.skills.items()}

    # ------------------------------------------------------------------ training
    @classmethod
    def train(cls, trials, config: str = "shdp-var2-wrench-pose", settings: TrainingSettings | None = None,
              skills=None, n_jobs: int = 1, progress: bool | None = None,
              scheduler: str | None = None, calibrate: bool = True, checkpoint=None) -> "SkillLibrary":
        """Train one model per skill on the skill segments of nominal `trials` (`skills`: a list of
        the names to model, each a skill of the trials; default every one); the chains run in
        `n_jobs` local processes or on the Dask scheduler at `scheduler` (same results).
        `calibrate=False` leaves the threshold to `calibrate_on` held-out trials (no inner-fold
        calibration, nor its warnings). With a `checkpoint` (an `introspection.checkpoint.Checkpoint`)
        each finished chain is kept there, and a rerun runs only the chains not finished."""
        lib, plan = cls.plan_training(trials, config, settings, skills)
        lib.finish_training(plan, lib._run(plan, n_jobs, scheduler, progress, checkpoint), calibrate)
        return lib

    @classmethod
    def plan_training(cls, trials, config: str = "shdp-var2-wrench-pose",
                      settings: TrainingSettings | None = None, skills=None) -> tuple["SkillLibrary", "ChainPlan"]:
        """The library before its chains (features, standardisation, noise floor) and the chains
        to run: `finish_training(plan, run_jobs(plan.jobs))` completes it."""
        trials = checked_trials(trials)
        if not trials:
            raise ValueError("no trials to train on")
        odd = not_nominal(trials)
        if odd:
            raise ValueError(f"trial(s) {', '.join(odd)} are not nominal: train on nominal recordings "
                             "(successes without an anomaly label)")
        cfg = get_config(config)
        settings = settings or TrainingSettings()
        names = training_skills(trials, skills)
        if not names:
            raise ValueError("no trial has labelled skills to train on (no skill segments in "
                             f"{', '.join(t.name for t in trials)})")
        lib = cls(cfg, settings, Standardizer(np.zeros(1), np.ones(1)), _rate(trials),
                  conditions=recording_conditions(trials), trained_on=[trial_digest(t) for t in trials])
        owners = {name: [] for name in names}
        raw = {name: lib.raw_segments(trials, name, owners[name]) for name in names}
        empty = [name for name, segs in raw.items() if not segs]
        if empty:
            need = lib.q * (cfg.lag + 2)
            longest = max((len(s) for t in trials for s in t.skills if s.name in empty), default=0)
            raise ValueError(f"no usable segment of skill(s) {', '.join(empty)} in the training trials: a "
                             f"segment needs {need} samples, the longest has {longest}; leave such skills out "
                             "(--skills, or --min-skill-samples N drops those shorter than N samples)")
        every = [y for segs in raw.values() for y in segs]
        warn_of_constant_channels(np.vstack(every)[:, :6])
        warn_of_scale_setting_samples(trials, names, cfg.with_pose)
        lib.standardizer = Standardizer.fit(every)
        lib.noise_floor = settings.noise_floor * feature_noise(every) / lib.standardizer.std
        return lib, lib._plan(raw, owners, _trial_names(trials))

    def add_skill(self, name: str, trials, n_jobs: int = 1, progress: bool | None = None,
                  replace: bool = False, scheduler: str | None = None) -> None:
        """Train a model for a new skill with the library's features, leaving the others as they
        are; its held-out trials join the calibration of the threshold."""
        if name in self.skills and not replace:
            raise ValueError(f"skill {name!r} is already in the library (pass replace=True to retrain it)")
        if self.calibration.source != "inner folds":
            raise ValueError(f"the library is calibrated on {self.calibration.source}, which have no statistic "
                             f"of skill {name!r}: add skills before calibrating on held-out trials, then "
                             "calibrate again")
        trials = checked_trials(trials)
        owners: list[int] = []
        segs = self.raw_segments(trials, name, owners)
        if not segs:
            raise ValueError(f"no usable segment of skill {name!r} in the trials given")
        plan = self._plan({name: segs}, {name: owners}, _trial_names(trials))
        self.finish_training(plan, self._run(plan, n_jobs, scheduler, progress))
        self.trained_on += [d for d in map(trial_digest, trials) if d not in self.trained_on]

    def add_anomaly_kind(self, name: str, trials, n_jobs: int = 1, replace: bool = False,
                         lead_s: float | None = None, hold_s: float | None = None) -> None:
        """Learn anomaly kind `name` from labelled anomalous trials of it (`anomaly.kind` and
        `onset_s` in the trial format; see `skills.anomaly_kinds`), leaving the skills and the
        other kinds as they are. The first kind fixes the window (`lead_s`, `hold_s`)."""
        if self.kinds is not None and name in self.kinds.models and not replace:
            raise ValueError(f"anomaly kind {name!r} is already in the library (pass replace=True to retrain it)")
        kinds = self.kinds
        if kinds is None:
            window = {k: v for k, v in (("lead_s", lead_s), ("hold_s", hold_s)) if v is not None}
            kinds = AnomalyKinds(self.rate_hz / self.q, **window)
        elif (lead_s is not None and lead_s != kinds.lead_s) or (hold_s is not None and hold_s != kinds.hold_s):
            raise ValueError("the library's kinds already read a window of lead "
                             f"{kinds.lead_s:g} s and hold {kinds.hold_s:g} s; retrain all kinds for another")
        trials = checked_trials(trials)
        for missing, names in unmodelled_skills(self.skills, trials).items():
            warnings.warn(f"labelled trial(s) {', '.join(names)} hold skills the library has no model of, "
                          f"{', '.join(missing)} (skills modelled: {', '.join(self.skills)}): an anomaly there "
                          "raises no alarm to learn the kind from (trials of another task?)")
        kinds.train_kind(self, name, trials, n_jobs)
        self.kinds = kinds   # only once learned: a kind that cannot be learned leaves no empty set of kinds

    def _plan(self, raw: dict[str, list[np.ndarray]], owners: dict[str, list[int]],
              trial_names: list[str]) -> "ChainPlan":
        """Per skill, the final chain on every segment and one chain per inner fold of the
        trials (the same folds for every skill, so each held-out trial has a held-out curve of
        each of its skills)."""
        settings, base = self.settings, self.settings.seed
        floor = self.scoring_floor
        segments = {name: [self.standardizer.transform(y) for y in segs] for name, segs in raw.items()}
        trial_folds = fold_plan(len(trial_names), settings.folds, _seed(base, "", -1))
        if settings.model_rate_hz > self.rate_hz:
            warnings.warn(f"a model rate of {settings.model_rate_hz:g} Hz (--model-rate) is above the recordings' "
                          f"{self.rate_hz:g} Hz: the models run at {self.rate_hz:g} Hz (frames are averaged "
                          "down, never up)")
        if settings.folds > len(trial_names) >= 2:
            warnings.warn(f"{settings.folds} inner folds asked for {len(trial_names)} training trials: "
                          f"leave-one-out ({len(trial_names)} folds) instead")
        chains = []
        for name, segs in segments.items():
            chains.append((name, (), _seed(base, name, 0)))
            for f, held_trials in enumerate(trial_folds):
                held = [i for i, owner in enumerate(owners[name]) if owner in set(held_trials.tolist())]
                if held and len(held) < len(segs):
                    chains.append((name, tuple(held), _seed(base, name, f + 1)))
        budget = self.segment_budget()
        jobs = [(run_fold, (self.config, settings, segments[name], held, seed, floor, budget))
                for name, held, seed in chains]
        most = budget[0] if budget else None
        costs = [sum(len(y[:most]) for i, y in enumerate(segments[name]) if i not in held)
                 for name, held, _ in chains]
        return ChainPlan(segments, owners, trial_names, chains, jobs, costs)

    def segment_budget(self) -> tuple[int, int] | None:
        """(frames, chunk frames) of a training segment the chains model (`settings.max_segment_s`
        and `chunk_s` in model frames, each at least lag + 2), None: whole segments."""
        if not self.settings.max_segment_s:
            return None
        frames = [max(int(round(s * self.rate_hz / self.q)), self.config.lag + 2)
                  for s in (self.settings.max_segment_s, self.settings.chunk_s)]
        return frames[0], frames[1]

    def _run(self, plan: "ChainPlan", n_jobs: int, scheduler: str | None, progress, checkpoint=None) -> list:
        show = os.isatty(2) if progress is None else progress
        return run_jobs(plan.jobs, n_jobs, scheduler, show, f"training {self.config.name}", plan.costs, checkpoint)

    def finish_training(self, plan: "ChainPlan", results: list, calibrate: bool = True) -> None:
        """Scorers, expected curves and (`calibrate`) the calibration from the results of `plan.jobs`."""
        settings, owners, trial_names = self.settings, plan.owners, plan.trial_names
        if len(results) != len(plan.chains):
            raise ValueError(f"finish_training: {len(results)} results for {len(plan.chains)} chains")
        scores = dict(self.calibration.scores)
        for name, segs in plan.segments.items():
            mine = [r for (n, _, _), r in zip(plan.chains, results) if n == name]
            # the final chain alone scores online: the very scorer the held-out curves of the
            # inner-fold chains (one chain each, the same settings) stand in for
            scorer, info, _ = mine[0]
            curves = {i: c for _, _, held in mine[1:] for i, c in held.items()}
            in_sample = not curves
            if in_sample:
                curves = {i: scorer.cumulative(y) for i, y in enumerate(segs)}
                if len(trial_names) > 1:
                    warnings.warn(f"skill {name!r} is in one training trial only ({trial_names[owners[name][0]]}): "
                                  "its expected curve is that trial's own and no held-out trial calibrates it, "
                                  "so new trials of it may false-alarm; record it in more trials, or leave it "
                                  "out (--skills)")
            info = dict(info, in_sample=in_sample)
            expected = expected_from([curves[i] for i in sorted(curves)], settings, scorer.dim,
                                     self.config.lag, self.window)
            self.skills[name] = SkillModel(scorer, expected, info)
            if calibrate:
                scores[name] = {} if in_sample else calibration_scores(
                    curves, [trial_names[o] for o in owners[name]], settings, scorer.dim, self.config.lag,
                    self.window)
        if not calibrate:
            return
        scheme = settings.threshold
        if scheme == "conformal" and not any(scores.values()):
            warnings.warn("fewer than two training trials: no held-out trial to calibrate the "
                          f"threshold on, using the paper's mu(t) - {settings.k:g} sigma(t)")
            scheme = "paper"
        self.calibration = Calibration.fit(scheme, scores, settings.consecutive,
                                           settings.false_alarm_rate, settings.k)
        self._warn_if_unbounded()

    def _warn_if_unbounded(self) -> None:
        cal = self.calibration
        if cal.scheme == "conformal" and cal.bound > cal.false_alarm_rate:
            warnings.warn(f"{cal.n_trials} held-out trials cannot bound the false-alarm "
                          f"rate at {cal.false_alarm_rate:g}: the threshold is their largest "
                          f"statistic, which bounds it at {cal.bound:.3g} "
                          f"(record at least {int(np.ceil(1 / cal.false_alarm_rate)) - 1} trials)")

    # ------------------------------------------------------------------ calibration on held-out trials
    def deployed_statistics(self, trial) -> dict[str, float]:
        """The trial's statistic per skill (its largest segment's) under the deployed models, the
        final chains that score online; segments too short to score, and skills the library
        lacks, are left out."""
        out: dict[str, float] = {}
        for seg in trial.skills:
            if seg.name not in self.skills or len(seg) < self.q * (self.config.lag + 2):
                continue
            pose = trial.pose[seg.slice] if self.config.with_pose else None
            if pose is not None and pose_missing(pose):
                raise ValueError(f"trial {trial.name!r}: no pose recorded in skill {seg.name!r}, "
                                 f"configuration {self.config.name} needs it")
            refuse_implausible(trial, seg, pose is not None)
            model = self.skills[seg.name]
            curve = model.scorer.cumulative(self.segment_features(trial.wrench[seg.slice], pose))
            if len(curve) < self.config.lag + 2:   # rows lost to missing samples
                continue
            stat = segment_statistic(anomaly_score_curve(curve, model.expected), self.config.lag,
                                     self.consecutive)
            out[seg.name] = max(out.get(seg.name, stat), stat)
        return out

    def path_differences(self, trial) -> list[str]:
        """How `trial` was recorded otherwise than the library's training trials (`conditions`): its
        rate, sensor driver or arm driver, each as "driver jr3-can, the library's is sim"; a driver
        that the recording or the library does not know (HIRO's) differs from none."""
        out = []
        rate = float(self.conditions.get("rate_hz", self.rate_hz))
        if float(trial.rate_hz) != rate:
            out.append(f"rate {trial.rate_hz} Hz, the library's is {rate} Hz")
        for key, what in (("driver", "driver"), ("arm", "arm")):
            known = [d for d in self.conditions.get(key + "s", []) if d != "unknown"]
            used = str((trial.meta or {}).get(key, "unknown"))
            if known and used != "unknown" and used not in known:
                out.append(f"{what} {used}, the library's is {', '.join(known)}")
        return out

    def calibrate_on(self, trials, false_alarm_rate: float | None = None) -> None:
        """Split-conformal calibration on nominal recordings that trained nothing, each scored by
        the deployed models: the threshold then bounds the rate for new trials exchangeable with
        these, with no assumption that the inner-fold chains score as the deployed ones do. The
        skill groups are formed for their number; the rate defaults to the library's own. A trial
        the library was trained on, one that is not nominal (`Trial.not_nominal`), or one recorded through another signal
        path (`path_differences`) is refused."""
        trials = checked_trials(trials)
        if not trials:
            raise ValueError("no nominal trials to calibrate on")
        seen = set(self.trained_on)
        trained = [t.name for t in trials if trial_digest(t) in seen]
        if trained:
            raise ValueError(f"calibration trial(s) {', '.join(trained)} trained this library: calibrate "
                             "on nominal recordings it never saw (record more, or train on fewer)")
        odd = not_nominal(trials)
        if odd:
            raise ValueError(f"calibration trial(s) {', '.join(odd)} are not nominal: calibrate on nominal "
                             "recordings (successes without an anomaly label)")
        for t in trials:
            differences = self.path_differences(t)
            if differences:
                raise ValueError(f"trial {t.name!r}: {'; '.join(differences)}: calibrate on recordings made "
                                 "through the library's signal path")
        rate = false_alarm_rate if false_alarm_rate is not None else (
            self.calibration.false_alarm_rate or self.settings.false_alarm_rate)
        scores: dict[str, dict[str, float]] = {}
        for name, trial in zip(_trial_names(trials), trials):
            for skill, stat in self.deployed_statistics(trial).items():
                scores.setdefault(skill, {})[name] = stat
        if not scores:
            raise ValueError("no calibration trial has a scorable segment of the library's skills "
                             f"({', '.join(self.skills)})")
        self.calibration = Calibration.fit("conformal", scores, self.consecutive, rate, self.settings.k,
                                           source="held-out trials")
        self._warn_if_unbounded()
        if self.kinds is not None and self.kinds.models:
            warnings.warn("the anomaly kinds were learned on windows at the old thresholds' alarms: "
                          "retrain them (train --library LIB --anomalies DATA... --replace-kinds) so "
                          "that their windows start where the new thresholds alarm")

    # ------------------------------------------------------------------ persistence
    def save(self, folder) -> None:
        """Write the library to a folder: library.json and one arrays file per skill."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        entries = {}
        for i, (name, model) in enumerate(self.skills.items()):
            file = f"skill-{i}.npz"
            with atomic_write(folder / file, "wb") as fh:
                np.savez(fh, **model.scorer.to_arrays())
            entries[name] = {"file": file, "expected": model.expected.to_dict(), "info": model.info}
        doc = {"format": FORMAT, "config": self.config.name, "settings": self.settings.to_dict(),
               "rate_hz": self.rate_hz, "conditions": self.conditions, "trained_on": self.trained_on,
               "calibration": self.calibration.to_dict(),
               "noise_floor": None if self.noise_floor is None else self.noise_floor.tolist(),
               "standardizer": self.standardizer.to_dict(), "skills": entries}
        if self.kinds is not None:
            files = {}
            for name, per_skill in self.kinds.models.items():
                for skill, model in per_skill.items():
                    files[(name, skill)] = f"kind-{len(files)}.npz"
                    with atomic_write(folder / files[(name, skill)], "wb") as fh:
                        np.savez(fh, **model.scorer.to_arrays())
            doc["anomaly_kinds"] = self.kinds.to_dict(files)
        write_text(folder / "library.json", json.dumps(doc, indent=1))

    @classmethod
    def load(cls, folder) -> "SkillLibrary":
        folder = Path(folder)
        if not folder.is_dir():
            raise FileNotFoundError(f"{folder}: no such folder" if not folder.exists()
                                    else f"{folder}: not a folder (a skill library is a folder)")
        path = folder / "library.json"
        if not path.is_file():
            raise FileNotFoundError(f"{folder}: no library.json (not a skill library folder)")
        try:
            doc = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: not valid JSON ({exc})") from None
        if not isinstance(doc, dict) or doc.get("format") != FORMAT:
            found = doc.get("format") if isinstance(doc, dict) else None
            raise ValueError(f"{path}: format {found!r}, this version reads {FORMAT!r}")
        config = read_field(path, doc, "config", get_config)
        # a library saved before the resolution floor, the evidence cap or the outlier density's
        # tails existed keeps scoring and identifying as it did; one saved before the dynamics
        # prior was a setting was trained with the paper's K
        settings = read_field(path, doc, "settings", lambda d: TrainingSettings.from_dict(
            {"resolution": 0.0, "frame_evidence_cap": 0.0, "outlier_tail": 0.0, "dynamics_precision": 10.0,
             **mapping(d)}))
        # one saved before calibrated thresholds scored with the paper's, as it still does
        calibration = read_field(path, doc, "calibration",
                                 lambda d: None if d is None else Calibration.from_dict(d), None)
        if calibration is None:
            warnings.warn(f"{path}: no calibration (a library saved before calibrated thresholds): "
                          f"scoring with the paper's threshold mu - {settings.k:g} sigma, "
                          f"{settings.consecutive} frames in a row; retrain it for a calibrated "
                          "false-alarm rate")
        floor = read_field(path, doc, "noise_floor", lambda d: None if d is None else feature_floor(d), None)
        lib = cls(config, settings, read_field(path, doc, "standardizer", Standardizer.from_dict),
                  read_field(path, doc, "rate_hz", positive_number), calibration=calibration,
                  conditions=read_field(path, doc, "conditions", lambda d: None if d is None else conditions(d), None),
                  trained_on=read_field(path, doc, "trained_on", names, None), noise_floor=floor)
        for name, entry in read_field(path, doc, "skills", mapping).items():
            where = f"{path}: skill {name!r}"
            if not isinstance(entry, dict):
                raise ValueError(f"{where}: must be an object, not {entry!r:.60}")
            arrays = model_arrays(folder, entry.get("file"), f"skill {name!r}")
            scorer = SkillScorer.from_arrays(config.lag, arrays, str(folder / entry["file"]))
            expected = read_field(where, entry, "expected", ExpectedCurve.from_dict)
            lib.skills[name] = SkillModel(scorer, expected, read_field(where, entry, "info", mapping, {}))
        if doc.get("anomaly_kinds") is not None:
            def load_scorer(file):
                return SkillScorer.from_arrays(config.lag, model_arrays(folder, file, "an anomaly kind"),
                                               str(folder / file))
            try:
                lib.kinds = AnomalyKinds.from_dict(doc["anomaly_kinds"], lib.rate_hz / lib.q, load_scorer)
            except (KeyError, TypeError) as exc:
                raise ValueError(f"{path}: field 'anomaly_kinds': bad or missing field ({exc})") from None
        dims = {m.scorer.dim for m in lib.skills.values()}
        if dims and dims != {len(lib.standardizer.mean)}:
            raise ValueError(f"{path}: skill models of dimension {sorted(dims)} do not match the "
                             f"standardisation's {len(lib.standardizer.mean)} features")
        return lib
