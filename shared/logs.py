"""Logging of every process: one line per record, JSON (`LVP_LOG_FORMAT=json`) or readable text, at
`LVP_LOG_LEVEL`.

Structured lines (a request, a job transition) are records whose `extra` holds FIELDS, a flat dict: JSON puts its
items beside `ts`, `level`, `logger` and `msg`; text appends them as `key=value`. `event(log, "request", ...)`
writes one.

MediaPipe prints start-up and first-inference noise to file descriptor 2 from native code, which no Python handler
sees and no environment variable silences in this build (GLOG_minloglevel and TF_CPP_MIN_LOG_LEVEL were tried):
TensorFlow Lite's minimal logger (`INFO: Created TensorFlow Lite XNNPACK delegate`, `WARNING: ... unaligned
buffer`) each time a landmarker is created, and glog-format warnings (`W0000 00:00:... inference_runner_litert.cc
...`) on its first frames. `drop_native_noise()` puts a pipe in place of descriptor 2 and a thread that passes on
every line but those (NATIVE_NOISE), as they come; the workers call it at start unless `LVP_LOG_LEVEL=debug`.
"""

import atexit
import json
import logging
import os
import re
import sys
import threading
from contextlib import suppress
from datetime import UTC, datetime
from typing import Any, Literal

FIELDS = "lvp_fields"
"""The `extra` key of a record's structured fields."""

LogFormat = Literal["text", "json"]
LogLevel = Literal["debug", "info", "warning", "error"]

NATIVE_NOISE = re.compile(
    rb"^(INFO|WARNING): "  # TensorFlow Lite's minimal logger; its errors (`ERROR: `) pass
    rb"|^[IW]\d{4} \d\d:\d\d:\d+\.\d+ +\d+ [\w.]+:\d+\] "  # glog/absl INFO and WARNING; E and F pass
)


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


def drop_native_noise() -> None:
    """From now on, pass what this process writes to descriptor 2 through a filter that drops NATIVE_NOISE lines.
    At exit, whatever is still in the pipe is passed on before the process ends."""
    sys.stderr.flush()
    original = os.dup(2)
    read_end, write_end = os.pipe()
    os.dup2(write_end, 2)
    os.close(write_end)

    def forward() -> None:
        with os.fdopen(read_end, "rb") as lines:
            for line in lines:
                if not NATIVE_NOISE.match(line):
                    # The reader gone (a closed terminal): go on draining, lest writers block on a full pipe.
                    with suppress(OSError):
                        os.write(original, line)

    thread = threading.Thread(target=forward, name="lvp-stderr-filter", daemon=True)
    thread.start()

    def drain() -> None:
        sys.stderr.flush()
        os.dup2(original, 2)  # closes the pipe's last write end: the thread reads to its end and stops
        thread.join(5)

    atexit.register(drain)
