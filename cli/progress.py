"""The progress line of a plan being followed: bar, share done, status, phase with the planner stage k/n, and an
estimate of the time left. On a terminal it is rewritten in place at every change; elsewhere (a log) a line is
written when the status or phase changes and at every tenth of the way."""

import time
from collections.abc import Callable
from typing import Any, TextIO

from shared.schemas.plan import TERMINAL

BAR_WIDTH = 30
MIN_OBSERVED_S = 2.0
"""Time the plan must have been seen moving before an estimate is shown: the first updates come in a burst."""


def duration(seconds: float) -> str:
    """`42s`, `3m05s`, `1h02m`."""
    seconds = max(0, round(seconds))
    if seconds < 60:
        return f"{seconds}s"
    if seconds < 3600:
        return f"{seconds // 60}m{seconds % 60:02d}s"
    return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m"


def phase_label(plan: dict[str, Any]) -> str:
    if plan["phase"] == "planning" and plan.get("stage"):
        return f"planning stage {plan['stage']}/{plan['num_stages']}"
    return str(plan["phase"])


class Progress:
    def __init__(self, stream: TextIO, clock: Callable[[], float] = time.monotonic) -> None:
        self.stream = stream
        self.clock = clock
        self.tty = stream.isatty()
        self.moving_since: tuple[float, float] | None = None
        """(time, progress) when the plan was first seen running: the rate since then gives the estimate."""
        self.last = ""
        self.logged: tuple[str, str, int] | None = None

    def eta(self, plan: dict[str, Any]) -> str:
        if plan["status"] in TERMINAL:
            total = (plan.get("timings") or {}).get("total_s")
            return f"took {duration(total)}" if total is not None else ""
        now, done = self.clock(), float(plan["progress"])
        if plan["status"] != "running":
            return "ETA --"
        if self.moving_since is None:
            self.moving_since = (now, done)
        start, done_then = self.moving_since
        if now - start < MIN_OBSERVED_S or done <= done_then:
            return "ETA --"
        return f"ETA {duration((now - start) * (1 - done) / (done - done_then))}"

    def line(self, plan: dict[str, Any]) -> str:
        filled = int(plan["progress"] * BAR_WIDTH)
        return (
            f"{plan['id']} [{'#' * filled}{'.' * (BAR_WIDTH - filled)}] {plan['progress']:4.0%} "
            f"{plan['status']:<9} {phase_label(plan):<20} {self.eta(plan)}"
        )

    def update(self, plan: dict[str, Any]) -> None:
        line = self.line(plan)
        if self.tty:  # padded, so that a shorter line covers the one before
            self.stream.write(f"\r{line:<{len(self.last)}}")
        else:
            key = (plan["status"], phase_label(plan), int(plan["progress"] * 10))
            if key == self.logged:
                return
            self.stream.write(f"{line}\n")
            self.logged = key
        self.stream.flush()
        self.last = line

    def close(self) -> None:
        if self.tty and self.last:
            self.stream.write("\n")
            self.stream.flush()
