"""The channels: topic names, their JSON Schemas and the JSON messages (Foxglove's Plot, State
Transitions and Raw Messages panels read them; `t` is seconds since the trial's first tick)."""
from __future__ import annotations

import json
import math

import numpy as np

_NUM = {"type": "number"}
_XYZ = {"type": "object", "properties": {"x": _NUM, "y": _NUM, "z": _NUM}}
_T = {"type": "number", "description": "seconds since the trial's first tick"}
_INT = {"type": "integer"}


def _or_null(type_: str, when: str) -> dict:
    # one type per field: Foxglove's JSON Schema reader takes no type lists (["string", "null"])
    return {"type": type_, "description": f"null {when}"}


# topic -> (schema name, JSON Schema)
CHANNELS: dict[str, tuple[str, dict]] = {
    "/wrench": ("introspection.Wrench", {
        "type": "object", "title": "raw wrench of one tick [N, N m]",
        "properties": {"t": _T, "force": _XYZ, "torque": _XYZ}}),
    "/pose": ("introspection.Pose", {
        "type": "object", "title": "tool pose [m, rad], R = Rz(yaw) Ry(pitch) Rx(roll); null where not measured",
        "properties": {"t": _T, "position": _XYZ, "orientation": {
            "type": "object", "properties": {"roll": _NUM, "pitch": _NUM, "yaw": _NUM}}}}),
    "/skill": ("introspection.Skill", {
        "type": "object", "title": "the running skill (or recovering), on change",
        "properties": {"t": _T, "name": {"type": "string"}, "attempt": _INT}}),
    "/introspection": ("introspection.Verdict", {
        "type": "object", "title": "the introspector's verdict, once per model frame",
        "properties": {"t": _T, "skill": {"type": "string"},
                       "identified": _or_null("string", "before a skill is identified"),
                       "confidence": _or_null("number", "when not finite"),
                       "loglik": _or_null("number", "when not finite"),
                       "threshold": _or_null("number", "when not finite"),
                       "anomaly": {"type": "boolean", "description": "score above the skill's threshold, or overtime"},
                       "kind": _or_null("string", "unless this verdict decides an alarm's kind"),
                       "score": _or_null("number", "when not finite or the introspector has no frame score"),
                       "overtime": {"type": "boolean", "description": "the skill ran over its overtime"},
                       "limit": {"type": "number", "description": "the skill's threshold k that score must "
                                 "cross; null when not finite or the introspector has none"}}}),
    "/events": ("introspection.Event", {
        "type": "object", "title": "skill starts, anomalies raised by plugins, the trial's end",
        "properties": {"t": _T, "event": {"type": "string"},
                       "skill": _or_null("string", "outside a skill"), "attempt": _INT,
                       "kind": _or_null("string", "when not known"),
                       "reason": _or_null("string", "when none is given"),
                       "source": _or_null("string", "when none is given"),
                       "outcome": {"type": "string"}, "anomalies": _INT, "recoveries": _INT,
                       "ticks": _INT}}),
}
TOPICS = tuple(CHANNELS)


def schema_bytes(topic: str) -> bytes:
    return json.dumps(CHANNELS[topic][1]).encode()


def _num(x: float):
    return float(x) if math.isfinite(x) else None   # JSON has no NaN or infinity


def encode(obj: dict) -> bytes:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()


# the per-tick messages of a batch of finite rows by %-formatting: twice as fast as json.dumps
_WRENCH = '{"t":%.17g,"force":{"x":%.17g,"y":%.17g,"z":%.17g},"torque":{"x":%.17g,"y":%.17g,"z":%.17g}}'
_POSE = ('{"t":%.17g,"position":{"x":%.17g,"y":%.17g,"z":%.17g},'
         '"orientation":{"roll":%.17g,"pitch":%.17g,"yaw":%.17g}}')


def tick_messages(t: np.ndarray, wrench: np.ndarray, pose: np.ndarray) -> tuple[list, list]:
    """(wrench messages, pose messages) of a batch of ticks: t (N,), wrench and pose (N, 6)."""
    finite = np.isfinite(t) & np.isfinite(wrench).all(axis=1) & np.isfinite(pose).all(axis=1)
    tl, wl, pl = t.tolist(), wrench.tolist(), pose.tolist()
    ws, ps = [], []
    for i, ok in enumerate(finite.tolist()):
        if ok:
            ws.append((_WRENCH % (tl[i], *wl[i])).encode())
            ps.append((_POSE % (tl[i], *pl[i])).encode())
        else:   # NaN (a pose not measured) is null in JSON
            ws.append(wrench_message(tl[i], wl[i]))
            ps.append(pose_message(tl[i], pl[i]))
    return ws, ps


def wrench_message(t: float, w) -> bytes:
    return encode({"t": t, "force": {"x": _num(w[0]), "y": _num(w[1]), "z": _num(w[2])},
                   "torque": {"x": _num(w[3]), "y": _num(w[4]), "z": _num(w[5])}})


def pose_message(t: float, p) -> bytes:
    return encode({"t": t, "position": {"x": _num(p[0]), "y": _num(p[1]), "z": _num(p[2])},
                   "orientation": {"roll": _num(p[3]), "pitch": _num(p[4]), "yaw": _num(p[5])}})


_VERDICT = ('{"t":%.17g,"skill":%s,"identified":%s,"confidence":%s,"loglik":%s,"threshold":%s,'
            '"anomaly":%s,"kind":%s,"score":%s,"overtime":%s,"limit":%s}')


def _json_num(x: float) -> str:
    return "%.17g" % x if math.isfinite(x) else "null"


def verdict_message(t: float, skill: str, identified, confidence: float, loglik: float,
                    threshold: float, anomaly: bool, kind, score: float, overtime: bool,
                    limit: float) -> bytes:
    """Names as JSON text already (json.dumps(name), or "null"), by the worker's cache."""
    return (_VERDICT % (t, skill, identified, _json_num(confidence), _json_num(loglik),
                        _json_num(threshold), "true" if anomaly else "false", kind, _json_num(score),
                        "true" if overtime else "false", _json_num(limit))).encode()


def plain(obj):
    """`obj` with non-finite floats as None, for JSON."""
    if isinstance(obj, float):
        return _num(obj)
    if isinstance(obj, dict):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    return obj if obj is None or isinstance(obj, (str, int, bool)) else str(obj)
