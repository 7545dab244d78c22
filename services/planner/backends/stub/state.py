"""The stub's JSON state between stages (`StageOutput.state`, stored in stage.json as `backend_state`)."""

from pydantic import Field

from services.planner.backends.stub.shading import SKINS, SLEEVES
from shared.schemas.common import Contract, Finite, Quat, Vec3

MAX_HISTORY = 21
"""Most history frames a stage may continue from (6 latent frames in the real model): the state keeps this many."""


class TailFrame(Contract):
    """One of the last frames of a stage: enough to redraw it and to continue its truth."""

    position: Vec3 = Field(description="Wrist joint (origin of the stub's hand frame H), camera frame, meters.")
    quaternion_wxyz: Quat = Field(description="Rotation from the hand frame H (stub hand_model) to the camera.")
    closure: Finite = Field(ge=0, le=1, description="Finger closure, 0 open .. 1 closed on the object.")
    palm_quaternion_wxyz: Quat = Field(description="The truth's wrist quaternion at this frame, sign included.")


class StubState(Contract):
    """Where the hand is when a stage ends and what it holds."""

    version: int = Field(1, ge=1, le=1)
    skin: int = Field(ge=0, lt=len(SKINS), description="Index of the skin tone (shading.SKINS), fixed for a plan.")
    sleeve: int = Field(ge=0, lt=len(SLEEVES), description="Index of the sleeve colour (shading.SLEEVES).")
    holding: bool = Field(description="Whether the hand holds the object, so the next stage places it.")
    height: Finite = Field(ge=0, description="Height of the held object above where it was picked up, meters.")
    tail: list[TailFrame] = Field(
        min_length=1, max_length=MAX_HISTORY, description="The stage's last frames, in order."
    )
