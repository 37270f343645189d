"""The skill library: one model per skill, its expected curve and threshold, saved to a folder."""
from __future__ import annotations

import json
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed
from tqdm import tqdm

from atomic_io import atomic_write, write_text
from introspection.datasets.trial import RECOVERY_SEGMENT
from introspection.evaluation.metrics import ExpectedCurve
from introspection.features import Standardizer
from introspection.skills.config import ModelConfig, TrainingSettings, get_config
from introspection.skills.scorer import SkillScorer
from introspection.skills.signals import decimation, raw_features
from introspection.skills.training import expected_from, fold_plan, run_fold

FORMAT = "introspection-skill-library/1"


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
        raise ValueError(f"trials recorded at different rates {rates}: resample them to one rate first")
    return rates[0]


class SkillLibrary:
    """Skill models of one configuration over shared, standardised features.

    One standardisation (fitted on all training segments) serves every skill, so that the
    models' log-likelihoods of the same frames are comparable densities.
    """

    def __init__(self, config: ModelConfig, settings: TrainingSettings, standardizer: Standardizer,
                 rate_hz: float, skills: dict[str, SkillModel] | None = None):
        self.config, self.settings, self.standardizer = config, settings, standardizer
        self.rate_hz = float(rate_hz)
        self.q = decimation(self.rate_hz, settings.model_rate_hz)
        self.skills: dict[str, SkillModel] = dict(skills or {})

    # ------------------------------------------------------------------ features
    def raw_segments(self, trials, skill: str) -> list[np.ndarray]:
        """Unstandardised feature rows of every segment of `skill` in `trials` (missing rows removed)."""
        out = []
        for trial in trials:
            if float(trial.rate_hz) != self.rate_hz:
                raise ValueError(f"trial {trial.name!r}: rate {trial.rate_hz} Hz, the library's is {self.rate_hz} Hz")
            for seg in trial.skills:
                if seg.name != skill or seg.end - seg.start < self.q * (self.config.lag + 2):
                    continue
                sl = slice(seg.start, seg.end)
                pose = trial.pose[sl] if self.config.with_pose else None
                if pose is not None and not np.isfinite(pose).all():
                    raise ValueError(f"trial {trial.name!r}: no pose recorded, configuration "
                                     f"{self.config.name} needs it")
                x = raw_features(trial.wrench[sl], pose, self.rate_hz, self.q, self.config.with_pose,
                                 self.settings.relative_pose)
                out.append(x[np.isfinite(x).all(axis=1)])
        return out

    def segment_features(self, wrench, pose=None) -> np.ndarray:
        """Standardised model features of one segment of raw signals (missing rows removed)."""
        x = raw_features(np.asarray(wrench, float), None if pose is None else np.asarray(pose, float),
                         self.rate_hz, self.q, self.config.with_pose, self.settings.relative_pose)
        x = x[np.isfinite(x).all(axis=1)]
        return self.standardizer.transform(x)

    def curves(self, wrench, pose=None) -> dict[str, np.ndarray]:
        """Cumulative log-likelihood of one segment under every skill model."""
        y = self.segment_features(wrench, pose)
        return {name: m.scorer.cumulative(y) for name, m in self.skills.items()}

    # ------------------------------------------------------------------ training
    @classmethod
    def train(cls, trials, config: str = "shdp-var2-wrench-pose", settings: TrainingSettings | None = None,
              skills=None, n_jobs: int = 1, progress: bool | None = None) -> "SkillLibrary":
        """Train one model per skill on the skill segments of nominal `trials`."""
        trials = list(trials)
        if not trials:
            raise ValueError("no trials to train on")
        cfg = get_config(config)
        settings = settings or TrainingSettings()
        # a recovery recorded in a training trial is the executor's state, not a skill to model
        names = skills or list(dict.fromkeys(s.name for t in trials for s in t.skills
                                             if s.name != RECOVERY_SEGMENT))
        lib = cls(cfg, settings, Standardizer(np.zeros(1), np.ones(1)), _rate(trials))
        raw = {name: lib.raw_segments(trials, name) for name in names}
        empty = [name for name, segs in raw.items() if not segs]
        if empty:
            raise ValueError(f"no usable segment of skill(s) {', '.join(empty)} in the training trials")
        lib.standardizer = Standardizer.fit([y for segs in raw.values() for y in segs])
        lib._train({name: [lib.standardizer.transform(y) for y in segs] for name, segs in raw.items()},
                   n_jobs, progress)
        return lib

    def add_skill(self, name: str, trials, n_jobs: int = 1, progress: bool | None = None,
                  replace: bool = False) -> None:
        """Train a model for a new skill with the library's features, leaving the others as they are."""
        if name in self.skills and not replace:
            raise ValueError(f"skill {name!r} is already in the library (pass replace=True to retrain it)")
        segs = self.raw_segments(list(trials), name)
        if not segs:
            raise ValueError(f"no usable segment of skill {name!r} in the trials given")
        self._train({name: [self.standardizer.transform(y) for y in segs]}, n_jobs, progress)

    def _train(self, segments: dict[str, list[np.ndarray]], n_jobs: int, progress) -> None:
        base = self.settings.seed
        jobs = []
        for name, segs in segments.items():
            jobs.append((name, (), _seed(base, name, 0)))
            for f, held in enumerate(fold_plan(len(segs), self.settings.folds, _seed(base, name, -1))):
                jobs.append((name, held, _seed(base, name, f + 1)))
        show = (os.isatty(2) if progress is None else progress)
        tasks = (delayed(run_fold)(self.config, self.settings, segments[name], held, seed)
                 for name, held, seed in jobs)
        results = Parallel(n_jobs=n_jobs, return_as="generator")(tasks)
        results = list(tqdm(results, total=len(jobs), desc=f"training {self.config.name}",
                            disable=not show, leave=False))
        for name, segs in segments.items():
            mine = [r for (n, _, _), r in zip(jobs, results) if n == name]
            scorer, info, _ = mine[0]
            if self.config.kind != "hmm" and len(mine) > 1:
                # score with samples of every chain: the final one and the inner folds' (one
                # chain can settle in a local mode that misses a brief state, e.g. the contact)
                scorer = SkillScorer.pooled([r[0] for r in mine], self.settings.scoring_samples)
            curves = {i: c for _, _, held in mine[1:] for i, c in held.items()}
            in_sample = not curves
            if in_sample:
                curves = {i: scorer.cumulative(y) for i, y in enumerate(segs)}
            info = dict(info, in_sample=in_sample)
            expected = expected_from([curves[i] for i in sorted(curves)], self.settings,
                                     scorer.dim, self.config.lag)
            self.skills[name] = SkillModel(scorer, expected, info)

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
               "rate_hz": self.rate_hz, "standardizer": self.standardizer.to_dict(), "skills": entries}
        write_text(folder / "library.json", json.dumps(doc, indent=1))

    @classmethod
    def load(cls, folder) -> "SkillLibrary":
        folder = Path(folder)
        path = folder / "library.json"
        if not path.is_file():
            raise FileNotFoundError(f"{folder}: no library.json (not a skill library folder)")
        try:
            doc = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: not valid JSON ({exc})") from None
        if doc.get("format") != FORMAT:
            raise ValueError(f"{path}: format {doc.get('format')!r}, this version reads {FORMAT!r}")
        try:
            config = get_config(doc["config"])
            lib = cls(config, TrainingSettings.from_dict(doc["settings"]),
                      Standardizer.from_dict(doc["standardizer"]), doc["rate_hz"])
            for name, entry in doc["skills"].items():
                where = folder / entry["file"]
                with np.load(where, allow_pickle=False) as npz:
                    scorer = SkillScorer.from_arrays(config.lag, dict(npz), str(where))
                lib.skills[name] = SkillModel(scorer, ExpectedCurve.from_dict(entry["expected"]), entry["info"])
        except KeyError as exc:
            raise ValueError(f"{path}: missing field {exc.args[0]!r}") from None
        dims = {m.scorer.dim for m in lib.skills.values()}
        if dims and dims != {len(lib.standardizer.mean)}:
            raise ValueError(f"{path}: skill models of dimension {sorted(dims)} do not match the "
                             f"standardisation's {len(lib.standardizer.mean)} features")
        return lib

