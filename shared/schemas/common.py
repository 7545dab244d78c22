"""Small value types used by several contracts."""

import math
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field

Robot = Literal["franka_panda", "g1_inspire", "none"]
HandSide = Literal["right", "left"]


def finite(value: float) -> float:
    if not math.isfinite(value):
        raise ValueError(f"must be a finite number, got {value}")
    return value


def not_bool(value: object) -> object:
    # JSON's true/false would otherwise be read as 1/0 where a number goes.
    if isinstance(value, bool):
        raise ValueError(f"must be a number, got {str(value).lower()}")
    return value


Finite = Annotated[float, BeforeValidator(not_bool), AfterValidator(finite)]
# A bounded number's bounds stand before the validators: after them, pydantic writes them into the JSON schema of a
# list's items as "ge"/"le", keywords JSON Schema does not have, where it should write minimum/maximum.
Fraction = Annotated[float, Field(ge=0, le=1), BeforeValidator(not_bool), AfterValidator(finite)]
NonNegative = Annotated[float, Field(ge=0), BeforeValidator(not_bool), AfterValidator(finite)]
Positive = Annotated[float, Field(gt=0), BeforeValidator(not_bool), AfterValidator(finite)]
Integer = Annotated[int, BeforeValidator(not_bool)]
Vec3 = Annotated[list[Finite], Field(min_length=3, max_length=3)]
Quat = Annotated[list[Finite], Field(min_length=4, max_length=4, description="w, x, y, z; unit norm")]
Mat3 = Annotated[list[Vec3], Field(min_length=3, max_length=3)]
Mat4 = Annotated[list[Annotated[list[Finite], Field(min_length=4, max_length=4)]], Field(min_length=4, max_length=4)]

TABLE_HEIGHT_LIMIT_M = 2.0
"""A table plane farther than this from the robot frame's origin is out of every robot's reach: such a value is a
mistake (millimetres, say, where meters go), and a table above the arm would leave it unchecked."""


def _table_height(value: float) -> float:
    if abs(value) > TABLE_HEIGHT_LIMIT_M:
        raise ValueError(
            f"must be within {TABLE_HEIGHT_LIMIT_M:g} m of the robot frame's origin (meters, not millimetres), "
            f"got {value:g}"
        )
    return value


TableHeight = Annotated[
    Finite,
    AfterValidator(_table_height),
    Field(json_schema_extra={"minimum": -TABLE_HEIGHT_LIMIT_M, "maximum": TABLE_HEIGHT_LIMIT_M}),
]


class Contract(BaseModel):
    """Base of every contract: unknown fields are an error, so a typo never passes silently."""

    model_config = ConfigDict(extra="forbid")


class Intrinsics(Contract):
    """Pinhole intrinsics in pixels of the image they are given for: a request's must give that image a field of view
    of 1-170 degrees across its longer side and put the principal point within one image size of it
    (shared.geometry.intrinsics_problem), and a plan's must do so for the planner frame too, once mapped onto it."""

    fx: Finite = Field(gt=0)
    fy: Finite = Field(gt=0)
    cx: Finite
    cy: Finite


class Calibration(Contract):
    """Camera-to-robot transform: p_R = rotation @ p_C0 + translation (meters)."""

    rotation: Mat3
    translation: Vec3 = [0.0, 0.0, 0.0]


class ImageTransform(Contract):
    """How the uploaded image became the planner's frame: u' = scale * u - offset_x, v' = scale * v - offset_y."""

    original_width: int
    original_height: int
    width: int
    height: int
    scale: float
    offset_x: float
    offset_y: float

    def map_intrinsics(self, k: Intrinsics) -> Intrinsics:
        return Intrinsics(
            fx=k.fx * self.scale,
            fy=k.fy * self.scale,
            cx=k.cx * self.scale - self.offset_x,
            cy=k.cy * self.scale - self.offset_y,
        )


class Problem(BaseModel):
    """RFC 9457 problem detail. `errors` lists field-level causes of a validation failure."""

    type: str = "about:blank"
    title: str
    status: int
    detail: str = ""
    instance: str | None = None
    errors: list[dict[str, Any]] | None = None
    report: dict[str, Any] | None = Field(None, description="The failed step's own report, e.g. a commands document.")
