"""For the telemetry tests: an MCAP file read back, and a stand-in introspector with verdicts
of known numbers."""
import json
from dataclasses import dataclass


def read_mcap(path):
    from mcap.reader import make_reader
    with open(path, "rb") as f:
        reader = make_reader(f)
        schemas = {ch.topic: s for s, ch, _ in reader.iter_messages()}
        f.seek(0)
        out = {}
        for _, ch, msg in make_reader(f).iter_messages(log_time_order=True):
            out.setdefault(ch.topic, []).append((msg.log_time, json.loads(msg.data)))
    return out, schemas


@dataclass
class StubVerdict:
    identified: str
    confidence: float
    loglik: dict
    threshold: float
    anomaly: bool
    fresh: bool


@dataclass
class ScoredStubVerdict(StubVerdict):
    score: float = 0.0
    overtime: bool = False
    limit: float = 10.0


class StubIntrospector:
    """A fresh verdict every 5th tick of a skill, the log-likelihood falling by 1 per frame and the
    frame score rising by 1 (anomalous past its limit 10, overtime past 12); the mate's verdicts
    carry no frame score, limit or overtime, as an introspector's need not."""

    def reset(self, skill):
        self.n, self.v = 0, None

    def update(self, row, skill):
        if self.n % 5 == 0:
            frame = self.n // 5
            self.v = StubVerdict(skill, 0.75, {skill: -float(frame)}, -10.0, frame > 10, True)
            if skill != "mate":
                self.v = ScoredStubVerdict(**self.v.__dict__, score=float(frame), overtime=frame > 12)
        elif self.v.fresh:
            self.v = type(self.v)(**{**self.v.__dict__, "fresh": False})
        self.n += 1
        return self.v


@dataclass
class KindStubVerdict(ScoredStubVerdict):
    kind: str | None = None


class FlushingStubIntrospector(StubIntrospector):
    """As StubIntrospector, and `flush()` (at each skill's end) finishes a last verdict, not fresh,
    that decides an alarm's kind, "wedged", as the real one does for an alarm pending then."""

    def flush(self):
        self.v = KindStubVerdict(**{**self.v.__dict__, "fresh": False}, kind="wedged")
        return self.v
