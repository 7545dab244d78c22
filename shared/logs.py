"""Logging of every process: one line per record, JSON (`LVP_LOG_FORMAT=json`) or readable text, at
`LVP_LOG_LEVEL`.

Structured lines (a request, a job transition) are records whose `extra` holds FIELDS, a flat dict: JSON puts its
items beside `ts`, `level`, `logger` and `msg`; text appends them as `key=value`. `event(log, "request", ...)`
writes one.

MediaPipe's LiteRT runtime prints INFO lines and an alignment warning to file descriptor 2 from native code each
time a hand landmarker is created, in TensorFlow Lite's minimal-logger format (`INFO: ...`, `WARNING: ...`), which
no Python handler sees and no environment variable silences (GLOG_minloglevel and TF_CPP_MIN_LOG_LEVEL were tried:
this build's logger ignores them). `native_noise_dropped()` runs such a block with descriptor 2 captured and writes
back every line but those, unless the root logger is at DEBUG (`LVP_LOG_LEVEL=debug`).
"""

import json
import logging
import os
import re
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import UTC, datetime
from typing import Any, Literal

FIELDS = "lvp_fields"
"""The `extra` key of a record's structured fields."""

LogFormat = Literal["text", "json"]
LogLevel = Literal["debug", "info", "warning", "error"]

NATIVE_NOISE = re.compile(rb"^(INFO|WARNING): ")
"""TensorFlow Lite's minimal logger; its errors (`ERROR: `) are kept."""


def event(log: logging.Logger, message: str, level: int = logging.INFO, **fields: Any) -> None:
    """Log one structured line: `message` and `fields` (flat, JSON-able values)."""
    log.log(level, message, extra={FIELDS: fields})


def _fields(record: logging.LogRecord) -> dict[str, Any]:
    return dict(getattr(record, FIELDS, None) or {})


class JsonFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        line: dict[str, Any] = {
            "ts": datetime.fromtimestamp(record.created, UTC).isoformat(timespec="milliseconds"),
            "level": record.levelname.lower(),
            "logger": record.name,
            "msg": record.getMessage(),
            **_fields(record),
        }
        if record.exc_info:
            line["exc"] = self.formatException(record.exc_info)
        return json.dumps(line, default=str, separators=(",", ":"))


class TextFormatter(logging.Formatter):
    def __init__(self) -> None:
        super().__init__("%(asctime)s %(levelname)s %(name)s %(message)s")

    def formatMessage(self, record: logging.LogRecord) -> str:  # logging's name
        line = super().formatMessage(record)
        pairs = " ".join(f"{key}={_text(value)}" for key, value in _fields(record).items() if value is not None)
        return f"{line} {pairs}" if pairs else line


def _text(value: Any) -> str:
    text = value if isinstance(value, str) else json.dumps(value, default=str)
    return json.dumps(text) if (not text or any(c in text for c in ' "=')) else text


def configure(log_format: LogFormat, level: LogLevel) -> None:
    """Send every logger's records to stderr in `log_format`, at `level` and above."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(JsonFormatter() if log_format == "json" else TextFormatter())
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(level.upper())


@contextmanager
def native_noise_dropped() -> Iterator[None]:
    """Run the block with file descriptor 2 captured, then write back what it printed but NATIVE_NOISE lines
    (other threads' lines included: they are only delayed)."""
    if logging.getLogger().isEnabledFor(logging.DEBUG):
        yield
        return
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            os.write(2, b"".join(line for line in sink if not NATIVE_NOISE.match(line)))
