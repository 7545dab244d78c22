"""The one settings object of the project. Every field is read from an `LVP_`-prefixed environment variable."""

from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="LVP_", extra="ignore")

    redis_url: str | None = Field(
        None,
        description="Redis URL. Unset: `lvp serve` starts an embedded Redis (append-only file in `redis/` "
        "beside the store) and sets it.",
    )
    store: str = Field(
        "./data/artifacts",
        description="Artifact store: a folder, or `s3://<bucket>/<prefix>` for an S3-compatible store that workers "
        "on several hosts share (credentials from the usual AWS variables: `AWS_ACCESS_KEY_ID`, ...).",
    )
    s3_endpoint_url: str | None = Field(
        None, description="S3 endpoint of an `s3://` store (radosgw, MinIO, ...); unset: AWS's for the region."
    )
    s3_region: str = Field("us-east-1", description="Region of the `s3://` store's bucket.")
    s3_presign: bool = Field(
        False,
        description="Answer artifact downloads of an `s3://` store with a 307 redirect to a presigned URL on the "
        "S3 endpoint (which clients must reach) instead of streaming them through the gateway.",
    )
    s3_presign_ttl_s: int = Field(900, ge=1, description="How long a presigned download URL stays valid, seconds.")
    s3_part_size_mb: int = Field(
        16, ge=5, description="Artifacts this large or larger upload to S3 in parts of this size (multipart), MiB."
    )
    s3_max_attempts: int = Field(
        8,
        ge=1,
        description="Tries of an S3 request that was throttled (503 SlowDown), failed on the server (5xx) or lost "
        "its connection, with exponential backoff and jitter.",
    )
    s3_lock_ttl_s: int = Field(
        30,
        ge=1,
        description="With an `s3://` store a plan's lock is a Redis lock; should its holder die, it frees itself "
        "after this many seconds (a living holder keeps extending it).",
    )
    planner_backend: Literal["stub", "lvp"] = Field("stub", description="Video planner backend.")
    model_dir: Path | None = Field(None, description="Folder with the LVP checkpoint and Wan 2.1 files (backend lvp).")
    model_config_dir: Path | None = Field(
        None,
        description="Folder of the lvp model's config.json files (transformer/, vae/, text_encoder/, "
        "image_encoder/); unset: the Wan 2.1 I2V 14B configs shipped in the repo. Tests point it at tiny ones.",
    )
    planner_device: str = Field(
        "auto", description="Device of the lvp backend: auto (first CUDA device, else CPU), cuda, cuda:N or cpu."
    )
    planner_dtype: Literal["auto", "bfloat16", "float16", "float32"] = Field(
        "auto", description="Weights dtype of the lvp transformer and encoders; auto: bfloat16 on CUDA, float32 on CPU."
    )
    planner_batch_guidance: bool = Field(
        False, description="Run the lvp guidance passes as one batched forward (faster, ~3x activation memory)."
    )
    planner_max_batch: int = Field(
        4,
        ge=1,
        description="Most candidates of a stage (best-of-N `samples`) the lvp backend denoises in one "
        "batched forward; more run in further chunks.",
    )
    planner_offload_encoders: bool = Field(
        False, description="Keep the lvp text and image encoders in CPU memory between encodings (~12 GB less GPU)."
    )
    hand_model: Path = Field(
        Path.home() / ".cache" / "lvp" / "hand_landmarker.task",
        description="MediaPipe hand landmarker bundle; `make setup` builds it from the mediapipe wheel.",
    )
    api_keys: str = Field("", description="Comma-separated API keys accepted as `Authorization: Bearer <key>`.")
    allow_anonymous: bool = Field(
        False, description="Accept requests without an API key (local `make serve`/`make demo` only)."
    )
    host: str = Field("127.0.0.1", description="Gateway bind address.")
    port: int = Field(8000, description="Gateway port.")
    url: str = Field("http://127.0.0.1:8000", description="Gateway URL the `lvp` client talks to.")
    api_key: str = Field("", description="API key the `lvp` client sends.")
    stage_timeout_s: int = Field(1800, description="Time limit of one planner stage, seconds.")
    job_timeout_s: int = Field(600, description="Time limit of one extractor or executor job, seconds.")
    heartbeat_ttl_s: int = Field(
        30, ge=3, description="A running job whose worker stops heartbeating for this long is retried, seconds."
    )
    job_retries: int = Field(2, description="Retries of a job whose worker died or failed transiently.")
    result_ttl_s: int = Field(86400, description="How long finished RQ job data stays in Redis, seconds.")
    failed_ttl_s: int = Field(7 * 86400, description="How long failed RQ job data stays in Redis, seconds.")
    retention_days: float = Field(30, description="Plan records and artifacts are removed after this many days.")
    max_queue_depth: int = Field(1000, description="Above this many queued planner jobs, POST answers 503.")
    rate_limit_per_minute: int = Field(120, description="POSTs per API key per minute; above it 429.")
    store_min_free_mb: float = Field(
        512,
        ge=0,
        description="Below this much free space on the artifact store, MiB, /readyz is unready and POST answers 507.",
    )
    max_connections: int = Field(
        1000, ge=1, description="Open connections one gateway process holds; beyond it a new one gets 503."
    )
    read_timeout_s: float = Field(
        10,
        gt=0,
        description="Request headers must arrive within this many seconds, and a body must bring "
        "LVP_MIN_BODY_RATE x this many bytes in each such period; else 408.",
    )
    min_body_rate: int = Field(16384, ge=1, description="Slowest accepted request body, bytes per second.")
    redis_pool_size: int = Field(
        64, ge=1, description="Redis connections per gateway client pool; more concurrent requests wait for one."
    )

    def keys(self) -> list[str]:
        return [k.strip() for k in self.api_keys.split(",") if k.strip()]


@lru_cache
def get_settings() -> Settings:
    return Settings()
