"""Errors of the executor. Each carries its data; the gateway maps them through their `shared.errors` base."""

from typing import TYPE_CHECKING

from shared.errors import InvalidInput, StageFailed

if TYPE_CHECKING:
    from shared.schemas.commands import RobotCommands


class NotARotation(InvalidInput):
    """The calibration's M is not a rotation (not orthonormal, or a reflection)."""

    def __init__(self, matrix: list[list[float]], orthonormality_error: float, determinant: float) -> None:
        super().__init__(
            f"calibration rotation must be a rotation matrix (orthonormal, det +1): |M^T M - I| = "
            f"{orthonormality_error:.3g}, det = {determinant:.6g}",
            rotation=matrix,
            orthonormality_error=orthonormality_error,
            determinant=determinant,
        )


class NotWithinLimits(InvalidInput):
    """A given joint configuration (initial_q) lies outside a joint's position limits."""

    def __init__(self, joint: str, value: float, lower: float, upper: float) -> None:
        super().__init__(
            f"initial_q for {joint} must be within [{lower:.4f}, {upper:.4f}] rad, got {value:.4f}",
            joint=joint,
            value=value,
            lower=lower,
            upper=upper,
        )


class WrongDimension(InvalidInput):
    """A vector has the wrong number of entries for the robot."""

    def __init__(self, what: str, expected: int, got: int) -> None:
        super().__init__(f"{what} must have {expected} values, got {got}", field=what, expected=expected, got=got)


class ExecutionFailed(StageFailed):
    """The plan could not be executed well enough (too few waypoints reached). `commands` is the full document with
    status "failed", so it can still be stored and downloaded."""

    def __init__(self, reason: str, commands: "RobotCommands") -> None:
        super().__init__(
            reason,
            robot=commands.robot,
            reached_fraction=commands.ik.reached_fraction,
            min_reached_fraction=commands.ik.min_reached_fraction,
            unreached_frames=[w.frame for w in commands.ik.waypoints if not w.reached],
        )
        self.commands = commands
