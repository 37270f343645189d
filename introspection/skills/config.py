"""The model configurations of the paper's comparison, and the training settings."""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields

from introspection.skills.calibration import FALSE_ALARM_RATE_RANGE, is_false_alarm_rate
from introspection.skills.values import is_number, is_whole


@dataclass(frozen=True)
class ModelConfig:
    """One row of the paper's Table I: the emission model and the features it sees.

    kind: "hmm" (parametric Gaussian HMM fitted by EM, the baseline), "gaussian" (sHDP-HMM) or
    "ar" (sHDP-VAR(order)-HMM); with_pose: the 6 pose values join the wrench and its derivative.
    """

    name: str
    kind: str
    order: int
    with_pose: bool

    @property
    def lag(self) -> int:
        return self.order if self.kind == "ar" else 0


CONFIGS = {c.name: c for c in (
    ModelConfig("hmm-wrench", "hmm", 0, False),
    ModelConfig("shdp-hmm-wrench", "gaussian", 0, False),
    ModelConfig("shdp-hmm-wrench-pose", "gaussian", 0, True),
    ModelConfig("shdp-var1-wrench", "ar", 1, False),
    ModelConfig("shdp-var1-wrench-pose", "ar", 1, True),
    ModelConfig("shdp-var2-wrench", "ar", 2, False),
    ModelConfig("shdp-var2-wrench-pose", "ar", 2, True),
)}


def get_config(name: str) -> ModelConfig:
    try:
        return CONFIGS[name]
    except KeyError:
        raise ValueError(f"unknown configuration {name!r}; choose from {', '.join(CONFIGS)}") from None


class SettingError(ValueError):
    """A training setting out of its range: `name` the setting, `requirement` what its value must
    be (a command names its own option for the setting in its place)."""

    def __init__(self, name: str, requirement: str):
        super().__init__(f"{name} {requirement}")
        self.name, self.requirement = name, requirement


# (settings, test, what a value must be); a float that is whole (5.0) counts as a whole number
_RULES = (
    (("sweeps", "truncation", "scoring_samples", "hmm_states", "consecutive"),
     lambda v: is_whole(v) and v >= 1, "must be a whole number >= 1"),
    (("folds",), lambda v: is_whole(v) and v >= 2, "must be a whole number >= 2"),
    (("seed",), lambda v: is_whole(v) and v >= 0, "must be a whole number >= 0"),
    (("model_rate_hz", "stray_frames_per_segment", "overtime", "window_s", "outlier_tail", "noise_floor",
      "resolution", "max_segment_s", "frame_evidence_cap"), lambda v: is_number(v) and v >= 0, "must be >= 0"),
    (("k", "sigma_floor", "dynamics_precision", "chunk_s"), lambda v: is_number(v) and v > 0, "must be positive"),
    (("outlier_rate",), lambda v: is_number(v) and 0 <= v < 1, "must lie in [0, 1)"),
    (("false_alarm_rate",), is_false_alarm_rate, FALSE_ALARM_RATE_RANGE),
    (("threshold",), lambda v: v in ("conformal", "paper"), "must be 'conformal' or 'paper'"),
    (("relative_pose", "robust_expected"), lambda v: isinstance(v, bool), "must be true or false"),
)


@dataclass(frozen=True)
class TrainingSettings:
    """How skill models are trained and scored.

    sweeps, truncation: of the Gibbs sampler (the paper: 500 and 20); scoring_samples: about how
    many kept posterior samples of the final chain score new data, evenly spaced (each sample
    costs one forward step per frame online);
    stray_frames_per_segment: a sample's states holding fewer than max(2, this x the number of
    training segments) frames in its sweep are left out of scoring; the default, 0, keeps every
    state that held two frames or more: a skill's brief ending event (the snap's release, the last
    one or two frames of an insert) gets a state of its own in each training segment, since each
    release differs, and pruning those states left the insert model nothing for its own ending
    (scored thousands of nats below the rest, so the insert was identified in 5 to 70% of the
    demo's segments, by chance of the chain; 100% with them kept); a positive value trades such
    coverage for per-tick work; folds: the inner k-fold giving each training segment a
    held-out curve for mu(t), sigma(t); model_rate_hz: signals are averaged over blocks of ticks
    down to about this rate before features are taken (0 keeps the recorded rate); the default,
    200 Hz, is the paper's control rate, at which a 200 Hz recording is modelled tick by tick:
    with blocks, a skill's ending event (the snap's force drop that ends an insert, one or two
    ticks) falls in the last full block of some segments and in the dropped tail of others, by
    the blocks' phase alone, so the model met it too rarely to keep a state for it and scored it
    as an outlier; hmm_states:
    states of the parametric baseline; k: the paper's anomaly threshold mu(t) - k sigma(t) (with
    threshold "paper");
    sigma_floor: the smallest sigma(t), in log-likelihood units (sigma(t) is also kept above the
    noise spread sqrt(t d / 2) of t frames); overtime: online, a skill still running after this
    many times its longest training segment is an anomaly too (0: never), as when a guarded move
    meets no contact because the part is missing; relative_pose: pose features relative to the
    pose at the skill's start instead of absolute (the paper's), so that a skill retried from a
    re-localised pose (a recovery) is not an anomaly for its position alone; robust_expected:
    mu(t), sigma(t) as the median and scaled median absolute deviation of the held-out curves
    instead of their mean and standard deviation (the paper's), for few training segments among
    which one outlier would widen sigma(t) for all; threshold: "conformal" (the threshold on the
    frame score z(t) = (mu(t) - c(t)) / sigma(t) calibrated on the held-out inner-fold trials so
    that at most `false_alarm_rate` of nominal trials are flagged, see `skills.calibration`) or
    "paper" (z(t) > k, the paper's mu(t) - k sigma(t)); consecutive: anomalous model frames in a
    row that raise an anomaly (the operating point the calibration is made for); noise_floor:
    every state's residual covariance is widened by (noise_floor x the recordings' own noise sd
    per feature)^2, so that differences below the sensor's noise and resolution are no outliers
    (0: the sampler's covariances as they are); resolution: every feature's floor is at least this
    share of its spread over the training frames (standardised units), so that no model wins or
    loses a frame by resolving a feature finer than that: a noiseless channel (a simulated pose, a
    held rotation) otherwise lets the sharpest model win on every frame that all models predict
    alike, whatever the skill (0: the noise floor alone); outlier_rate: the share eps of frames scored as
    outliers, uniform over the standardised feature box (`SkillScorer`): one frame no state
    explains costs a bounded number of nats (0: none, the paper's); outlier_tail: that density
    falls off outside the box exponentially with this scale (standardised units), so that a frame
    far outside every training range costs more than one just outside it and the anomaly score
    ranks deviations by size (0: the box's value everywhere, a bounded cost); window_s: a frame's score is
    also taken on the log-likelihood of the last window_s seconds of frames against the held-out
    spread of such windows, so that a brief event late in a long skill (a collision) is not
    diluted by the spread the cumulative curve has grown over seconds (0: the cumulative score
    alone, the paper's); max_segment_s: the chains
    model at most this many seconds of each training segment (0: all of it), in contiguous chunks
    of at least chunk_s seconds spread evenly from the segment's start to its end, each its own
    sequence (`skills.segment_budget`; chunk_s >= max_segment_s: the first max_segment_s seconds
    alone), while held-out curves, expected curves and the calibration score the segments whole:
    HIRO 2016's mates hold a steady contact for 31 to 112 s, 90% of the frames and of the training
    time. The default, 10 s in chunks of 1 s, trains that library on about a fifth of the CPU time
    (as 2 s chunks do); in leave-one-out runs (five seeds) it identified 95.2% of the 2016 skills in
    every seed (whole segments: 81.9% on average; 2 s chunks 94.3%) with the same flagged trials
    and the same AUC on average as whole segments, and every 2012 S-22..S-30 segment (2 s chunks
    lost S-26's mate), but later decisions on the mate in some seeds (README); the first 10 s alone
    had lost a mate whose late frames the mate model never saw; frame_evidence_cap: identification
    counts at most this many nats of one model frame against a model, behind the frame's best
    model (a censored log-likelihood ratio, `evaluation.metrics.capped_evidence`), so that a brief
    event one model never saw (a hook brushing its wall for 0.2 s of an insert) does not outweigh
    the seconds that model explains best (0: uncapped, the paper's); it changes identification
    alone, not the anomaly score; dynamics_precision: K of the VAR models' matrix-normal prior
    A ~ MN(0, Sigma, K I), a column precision in standardised units: the prior counts as K frames
    of unit-scale regressors, so it shrinks a skill's dynamics the more, the fewer and the
    smoother its training frames are; the paper's K = 10 left the 2012 inserts (0.94 s at 200 Hz)
    so little of their motion that the align model explained them better and took every one
    under the wrench-only VAR models; the default, 0.1, identifies 18 of those 20 (docs,
    algorithm.md section 1).
    """

    sweeps: int = 500
    truncation: int = 20
    scoring_samples: int = 5
    stray_frames_per_segment: float = 0.0
    folds: int = 5
    model_rate_hz: float = 200.0
    hmm_states: int = 5
    k: float = 3.0
    sigma_floor: float = 1.0
    overtime: float = 1.5
    relative_pose: bool = False
    robust_expected: bool = False
    threshold: str = "conformal"
    false_alarm_rate: float = 0.05
    consecutive: int = 3
    noise_floor: float = 1.0
    resolution: float = 0.05
    outlier_rate: float = 1e-3
    outlier_tail: float = 1.0
    window_s: float = 0.1
    max_segment_s: float = 10.0
    chunk_s: float = 1.0
    frame_evidence_cap: float = 10.0
    dynamics_precision: float = 0.1
    seed: int = 0

    def __post_init__(self):
        for names, valid, requirement in _RULES:
            for name in names:
                value = getattr(self, name)
                if not valid(value):
                    raise SettingError(name, f"{requirement}, not {value!r}")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "TrainingSettings":
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown training settings: {', '.join(sorted(unknown))}")
        return cls(**d)
