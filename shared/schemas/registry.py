"""Every versioned JSON document the project exchanges, by its `schema` name, for export under openapi/schemas/."""

from pydantic import BaseModel

from shared.schemas.commands import RobotCommands
from shared.schemas.manifest import Manifest
from shared.schemas.plan import Plan
from shared.schemas.stage import CandidateScore, HandTruth, StageInfo
from shared.schemas.trajectory import HandTrajectory

DOCUMENTS: dict[str, type[BaseModel]] = {
    "lvp.plan/v1": Plan,
    "lvp.stage/v1": StageInfo,
    "lvp.hand_truth/v1": HandTruth,
    "lvp.candidate_score/v1": CandidateScore,
    "lvp.manifest/v1": Manifest,
    "lvp.hand_trajectory/v1": HandTrajectory,
    "lvp.robot_commands/v1": RobotCommands,
}


def file_name(schema: str) -> str:
    """`lvp.hand_trajectory/v1` -> `hand_trajectory.v1.json`."""
    name, version = schema.removeprefix("lvp.").split("/")
    return f"{name}.{version}.json"
