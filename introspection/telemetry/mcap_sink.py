"""Channels into an MCAP file (the `mcap` library; JSON messages with JSON Schema, zstd chunks).
Written through `atomic_io` (a temporary name, renamed when the trial ends), so a crash leaves no
half file under the real name; the trial's CSV stays the recording the loader reads."""
from __future__ import annotations

from pathlib import Path

from atomic_io import atomic_write

from .channels import CHANNELS, schema_bytes


class McapSink:
    def __init__(self, path):
        from mcap.writer import Writer
        self.path = Path(path)
        self._target = atomic_write(self.path, "wb")
        self._writer = Writer(self._target.__enter__())
        self._writer.start(profile="", library="introspection")
        self._ids = {}
        for topic, (name, _) in CHANNELS.items():
            sid = self._writer.register_schema(name=name, encoding="jsonschema", data=schema_bytes(topic))
            self._ids[topic] = self._writer.register_channel(topic=topic, message_encoding="json",
                                                             schema_id=sid)
        self._seq = dict.fromkeys(CHANNELS, 0)
        self.messages = 0

    def write(self, topic: str, log_time_ns: int, data: bytes) -> None:
        self._seq[topic] += 1
        self._writer.add_message(self._ids[topic], log_time=log_time_ns, data=data,
                                 publish_time=log_time_ns, sequence=self._seq[topic])
        self.messages += 1

    def close(self) -> Path:
        self._writer.finish()
        self._target.__exit__(None, None, None)   # flushed, synced and renamed
        return self.path

    def abandon(self) -> None:
        """The process is ending mid-trial: remove the temporary file."""
        err = RuntimeError("trial not finished")
        try:
            self._target.__exit__(RuntimeError, err, None)
        except RuntimeError:
            pass
