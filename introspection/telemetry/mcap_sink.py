"""Channels into an MCAP file (the `mcap` library; JSON messages with JSON Schema, zstd chunks).
Written under a temporary name and renamed when closed, so a crash leaves no half file under the
real name (the trial's CSV stays the recording the loader reads)."""
from __future__ import annotations

import os
from pathlib import Path

from .channels import CHANNELS, schema_bytes


class McapSink:
    def __init__(self, path):
        from mcap.writer import Writer
        self.path = Path(path)
        self._tmp = self.path.with_name(self.path.name + ".part")
        self._file = open(self._tmp, "wb")
        self._writer = Writer(self._file)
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
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        os.replace(self._tmp, self.path)
        return self.path

    def abandon(self) -> None:
        self._file.close()
        self._tmp.unlink(missing_ok=True)
