"""The plan: what a client asks for (`PlanOptions`, `PlanRequest`), what the gateway stores once (`PlanSpec`),
what workers update as they run (`JobState`), and what a client reads back (`Plan`)."""

import unicodedata
from datetime import datetime
from typing import Annotated, Literal

from pydantic import AfterValidator, BeforeValidator, Field, field_validator, model_validator

from shared.schemas.common import (
    Calibration,
    Contract,
    Finite,
    HandSide,
    ImageTransform,
    Integer,
    Intrinsics,
    Problem,
    Robot,
    TableHeight,
    not_bool,
)
from shared.schemas.stage import CandidateScore
from shared.schemas.trajectory import Quality
from shared.webhook_targets import MAX_URL_CHARS, check_syntax

Status = Literal["queued", "running", "succeeded", "failed", "canceled"]
Phase = Literal["queued", "planning", "extracting", "executing", "done"]
TERMINAL: frozenset[str] = frozenset({"succeeded", "failed", "canceled"})

HISTORY_FRAMES = (1, 5, 9, 13, 17, 21)
MAX_STAGES = 8
MAX_SAMPLES = 8
MAX_INSTRUCTION_CHARS = 1000


def _plain_text(value: str) -> str:
    if not value.strip():
        raise ValueError("must not be blank")
    control = next((c for c in value if unicodedata.category(c) == "Cc"), None)
    if control is not None:
        raise ValueError(f"must not contain control characters, got U+{ord(control):04X}")
    return value


Instruction = Annotated[str, Field(min_length=1, max_length=MAX_INSTRUCTION_CHARS), AfterValidator(_plain_text)]
WebhookEvent = Literal["start", "stage", "completed"]
WEBHOOK_FIELDS = {"webhook", "webhook_events"}


def _webhook_url(value: str) -> str:
    check_syntax(value)
    return value


def _event_list(value: object) -> object:
    """A form field gives the events as one comma-separated text."""
    return [part.strip() for part in value.split(",")] if isinstance(value, str) else value


class Webhook(Contract):
    """Where a plan's events are sent, signed (see README, Webhooks), and which of them."""

    url: str
    events: list[WebhookEvent]


class WebhookSecret(Contract):
    """`GET /v1/webhook-secret`: the key that signs the caller's webhooks."""

    secret: str = Field(description="whsec_ + base64 of the HMAC-SHA256 key (Standard Webhooks).")


class WebhookFields(Contract):
    """The webhook fields of `POST /v1/plans` and `POST /v1/extractions`."""

    webhook: Annotated[str, Field(max_length=MAX_URL_CHARS), AfterValidator(_webhook_url)] | None = Field(
        None, description="http(s) URL that receives the plan's status document, signed, at each chosen event."
    )
    webhook_events: Annotated[list[WebhookEvent], BeforeValidator(_event_list), Field(min_length=1)] = Field(
        default=["completed"],
        description="Events sent to `webhook`: start (the first job starts), stage (a planner stage, the "
        "extraction or the execution ends), completed (succeeded, failed or canceled). A form field takes "
        "them comma-separated.",
    )

    @model_validator(mode="after")
    def _events_need_a_webhook(self) -> "WebhookFields":
        if "webhook_events" in self.model_fields_set and self.webhook is None:
            raise ValueError("webhook_events needs a webhook URL")
        return self

    def webhook_target(self) -> Webhook | None:
        if self.webhook is None:
            return None
        return Webhook(url=self.webhook, events=list(dict.fromkeys(self.webhook_events)))


class PlanOptions(Contract):
    """Everything about a plan besides its image and instructions. Defaults follow the reference implementation."""

    robot: Robot = "franka_panda"
    seed: Annotated[int, Field(ge=0, le=2**32 - 1), BeforeValidator(not_bool)] | None = Field(
        None, description="Sampling seed; drawn by the gateway when absent."
    )
    steps: Integer = Field(40, ge=1, le=200, description="Denoising steps per stage.")
    text_guidance: Finite = Field(2.0, ge=0, le=20, description="Text CFG weight w_text.")
    history_guidance: Finite = Field(1.5, ge=0, le=20, description="History guidance weight w_hist.")
    history_frames: Integer = Field(1, description="Frames of the previous stage a stage conditions on: 1, 5, ..., 21.")
    intrinsics: Intrinsics | None = Field(None, description="Pinhole intrinsics of the uploaded image, pixels.")
    calibration: Calibration | None = Field(None, description="Camera-to-robot transform; default: robot profile's.")
    hand: HandSide = Field("right", description="Which hand the extractor tracks.")
    table_height: TableHeight | None = Field(
        None,
        description="Height (m) of the table plane in the robot frame R (z up) that the commands are checked "
        "against; null: the robot profile's.",
    )
    samples: Integer = Field(
        1,
        ge=1,
        le=MAX_SAMPLES,
        description="Candidates per stage (best-of-N): each is extracted "
        "(and executed), scored, and the best one continues the plan.",
    )

    @field_validator("history_frames")
    @classmethod
    def _history_frames(cls, value: int) -> int:
        if value not in HISTORY_FRAMES:
            raise ValueError(f"history_frames must be 1, 5, 9, 13, 17 or 21, got {value}")
        return value


class PlanForm(PlanOptions, WebhookFields):
    """`POST /v1/plans` as multipart/form-data, less the image file: `instruction` repeated once per stage."""

    instruction: Annotated[list[Instruction], Field(min_length=1, max_length=MAX_STAGES)]

    def options(self) -> PlanOptions:
        return PlanOptions.model_validate(self.model_dump(exclude={"instruction", *WEBHOOK_FIELDS}))


class ExtractionForm(WebhookFields):
    """`POST /v1/extractions` as multipart/form-data, less the video and depth files."""

    robot: Robot = "franka_panda"
    intrinsics: Intrinsics | None = Field(None, description="Pinhole intrinsics of the video's frames, pixels.")
    calibration: Calibration | None = None
    hand: HandSide = "right"
    table_height: TableHeight | None = None


class PlanRequest(PlanOptions, WebhookFields):
    """`POST /v1/plans` as application/json: the image as a base64 data URI, one instruction per stage."""

    image: str = Field(description="data:image/png;base64,... (PNG, JPEG or WebP)")
    instruction: Instruction | Annotated[list[Instruction], Field(min_length=1, max_length=MAX_STAGES)]

    def instructions(self) -> list[str]:
        return [self.instruction] if isinstance(self.instruction, str) else list(self.instruction)

    def options(self) -> PlanOptions:
        return PlanOptions.model_validate(self.model_dump(exclude={"image", "instruction", *WEBHOOK_FIELDS}))


class JobRef(Contract):
    """One job of a plan's chain. `name` is unique in the plan: planner-1..n, extractor, executor."""

    name: str
    queue: Literal["planner", "extractor", "executor"]
    func: str = Field(description="Dotted path of the job function; the gateway never imports it.")
    stage: int | None = Field(None, description="1-based planner stage, for planner and candidate jobs.")
    candidate: int | None = Field(None, description="1-based candidate of the stage, for a candidate's jobs.")
    weight: float = Field(1.0, description="Share of the plan's progress this job accounts for.")
    depends_on: list[str] | None = Field(
        None, description="Names of the jobs this one waits for; null: the job before it in the chain."
    )


class PlanSpec(Contract):
    """The immutable part of a plan record, written once by the gateway."""

    model_config = {"frozen": True}

    id: str
    kind: Literal["plan", "extraction"] = "plan"
    owner: str = Field(description="Digest of the API key that created the plan (never the key).")
    created_at: datetime
    instructions: list[str]
    options: PlanOptions
    image: ImageTransform | None = None
    intrinsics: Intrinsics | None = Field(None, description="Intrinsics of the planner frame (832x480), pixels.")
    intrinsics_source: Literal["request", "default"] = "default"
    jobs: list[JobRef]
    request_id: str | None = Field(None, description="X-Request-ID of the request that created it; its jobs log it.")
    webhook: Webhook | None = None

    @property
    def path(self) -> str:
        """The resource's URL path: /v1/plans/{id} or /v1/extractions/{id}."""
        return f"/v1/{'plans' if self.kind == 'plan' else 'extractions'}/{self.id}"


class ExtractionQuality(Contract):
    """What an extraction measured, copied from its trajectory's quality for the status document."""

    detection_rate: float = Field(ge=0, le=1, description="Share of frames in which the hand was found.")
    measured_fraction: float = Field(ge=0, le=1, description="Share of frames the hand model explained.")
    handedness_score: float | None = Field(
        None, ge=0, le=1, description="MediaPipe's score for the requested hand (see the trajectory's quality)."
    )
    depth_unused: str | None = Field(None, description="Why the depth map given was not used (see the trajectory's).")

    @classmethod
    def of(cls, quality: Quality) -> "ExtractionQuality":
        """The fields of a trajectory's quality that the status document shows."""
        return cls.model_validate(quality.model_dump(include=set(cls.model_fields)))


class JobState(Contract):
    """Live state of one job, written by its worker."""

    model_config = {"frozen": True}  # updates are copies, so the status route can share parses

    name: str
    stage: int | None = None
    status: Status = "queued"
    progress: float = Field(0.0, ge=0, le=1)
    started_at: datetime | None = None
    finished_at: datetime | None = None
    attempts: int = 0
    backend: str | None = None
    error: Problem | None = None
    candidates: list[CandidateScore] | None = Field(
        None, description="A select job's result: the scores of its stage's candidates, the chosen one marked."
    )
    quality: ExtractionQuality | None = Field(None, description="Extractor jobs, once they succeed.")


class CandidateView(Contract):
    """One candidate of a best-of-N stage, as the status document shows it."""

    candidate: int = Field(ge=1)
    status: Status = Field(description="Of its extraction and execution jobs together.")
    score: CandidateScore | None = Field(None, description="Once the stage's candidates are all scored.")
    links: dict[str, str] = Field(description="Its artifacts that exist: video, trajectory, commands, score.")


class StageCandidates(Contract):
    stage: int = Field(ge=1)
    chosen: int | None = Field(None, description="The candidate that continues the plan, once chosen.")
    candidates: list[CandidateView]


class Timings(Contract):
    queued_s: float | None = Field(None, description="From creation to the first job starting.")
    planning_s: float | None = None
    extracting_s: float | None = None
    executing_s: float | None = None
    total_s: float | None = Field(
        None, description="From creation to the end (while unfinished: to the plan's last update, `updated_at`)."
    )


class Plan(Contract):
    """`GET /v1/plans/{id}`: the plan as a client sees it."""

    schema_: Literal["lvp.plan/v1"] = Field("lvp.plan/v1", alias="schema")
    id: str
    kind: Literal["plan", "extraction"] = "plan"
    status: Status
    phase: Phase
    stage: int | None = Field(None, description="Planner stage being worked on (1-based) while planning.")
    num_stages: int
    progress: float = Field(ge=0, le=1)
    instructions: list[str]
    options: PlanOptions
    stages: list[JobState]
    candidates: list[StageCandidates] = Field(
        default_factory=list, description="Best-of-N (`samples` > 1): each stage's candidates with their scores."
    )
    extraction: JobState | None = None
    execution: JobState | None = None
    backends: dict[str, str]
    timings: Timings
    error: Problem | None = None
    created_at: datetime
    updated_at: datetime
    links: dict[str, str]

    model_config = {"populate_by_name": True}


class PlanPage(Contract):
    """`GET /v1/plans`: the caller's plans, newest first."""

    items: list[Plan]
    next_cursor: str | None = Field(None, description="Pass as ?cursor= for the next page; null on the last page.")
