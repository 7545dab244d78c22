"""The S3 artifact store: `LVP_STORE=s3://<bucket>/<prefix>`, objects `<prefix>/<plan id>/<name>`, on any
S3-compatible server (`LVP_S3_ENDPOINT_URL`: radosgw, MinIO; unset: AWS). Credentials come the usual AWS ways
(`AWS_ACCESS_KEY_ID`/`AWS_SECRET_ACCESS_KEY`, a profile, an instance role), read by boto3 itself.

Publishing is atomic without a temporary key: S3 makes an object visible only once its PUT (or, from
`LVP_S3_PART_SIZE_MB` up, its multipart upload's completion) succeeded, so a reader sees the old object or the new
one, and a writer killed mid-upload leaves no object (s3transfer aborts a failed multipart upload; the parts of a
killed one are aborted with its plan by `delete_plan`, and a bucket lifecycle rule should abort stale ones). The
manifest is written after the artifacts it lists (shared.jobs.publish_artifacts), as on a folder.

Every request is retried, with exponential backoff and jitter, when throttled (503 SlowDown), when the server
fails (5xx) and when the connection fails or times out: botocore's "standard" retry mode, `LVP_S3_MAX_ATTEMPTS`
tries in all.

The plan's lock is a Redis lock (shared.plan_lock): the workers sharing the bucket live on several hosts.
"""

import io
from collections.abc import Iterator
from contextlib import AbstractContextManager
from typing import IO, Any
from urllib.parse import urlsplit

import boto3
from boto3.s3.transfer import TransferConfig
from botocore.config import Config
from botocore.exceptions import ClientError
from redis import Redis

from shared.errors import InsufficientStorage, InvalidInput, NotFound
from shared.plan_lock import plan_lock
from shared.settings import Settings
from shared.store import PLAN_ID, ArtifactStat, Store, check_name, check_plan_id, content_type

MIB = 2**20
NOT_FOUND = {"404", "NoSuchKey", "NotFound"}
OUT_OF_SPACE = {"QuotaExceeded", "EntityTooLarge"}
DELETE_BATCH = 1000
"""The most keys one DeleteObjects request takes."""


def s3_client(settings: Settings) -> Any:
    """A boto3 S3 client for `LVP_S3_*`, with retries on throttling, server errors and lost connections."""
    config = Config(
        retries={"total_max_attempts": settings.s3_max_attempts, "mode": "standard"},
        connect_timeout=5,
        read_timeout=60,
        # Path-style addressing (`endpoint/bucket/key`) is what a self-hosted endpoint's name resolves for.
        s3={"addressing_style": "path"} if settings.s3_endpoint_url else {},
    )
    return boto3.session.Session().client(
        "s3", endpoint_url=settings.s3_endpoint_url, region_name=settings.s3_region, config=config
    )


def parse_url(url: str) -> tuple[str, str]:
    """(bucket, prefix) of `s3://bucket/prefix`; the prefix may be empty."""
    parts = urlsplit(url)
    if parts.scheme != "s3" or not parts.netloc or parts.query or parts.fragment:
        raise InvalidInput(f"LVP_STORE={url!r}: expected s3://<bucket>/<prefix>")
    return parts.netloc, parts.path.strip("/")


def _code(error: ClientError) -> str:
    return str(error.response.get("Error", {}).get("Code", ""))


class S3Store(Store):
    """Artifacts as objects `<prefix>/<plan id>/<name>` of `bucket`."""

    def __init__(
        self,
        bucket: str,
        prefix: str,
        client: Any,
        redis: Redis,
        part_size: int = 16 * MIB,
        presign_ttl_s: int | None = None,
        lock_ttl_s: float = 30,
    ) -> None:
        self.bucket = bucket
        self.root = f"{prefix.strip('/')}/" if prefix.strip("/") else ""
        self.client = client
        self.redis = redis
        self.presign_ttl_s = presign_ttl_s
        self.lock_ttl_s = lock_ttl_s
        self.transfer = TransferConfig(multipart_threshold=part_size, multipart_chunksize=part_size, use_threads=False)

    @classmethod
    def from_settings(cls, settings: Settings, redis: Redis) -> "S3Store":
        bucket, prefix = parse_url(settings.store)
        return cls(
            bucket,
            prefix,
            s3_client(settings),
            redis,
            part_size=settings.s3_part_size_mb * MIB,
            presign_ttl_s=settings.s3_presign_ttl_s if settings.s3_presign else None,
            lock_ttl_s=settings.s3_lock_ttl_s,
        )

    def _folder(self, plan_id: str) -> str:
        return f"{self.root}{check_plan_id(plan_id)}/"

    def key(self, plan_id: str, name: str) -> str:
        return self._folder(plan_id) + check_name(name)

    def put(self, plan_id: str, name: str, data: bytes) -> None:
        key = self.key(plan_id, name)
        try:
            self.client.upload_fileobj(
                io.BytesIO(data), self.bucket, key, ExtraArgs={"ContentType": content_type(name)}, Config=self.transfer
            )
        except ClientError as error:  # a quota: the job fails with 507, as on a full disk
            if _code(error) in OUT_OF_SPACE:
                raise InsufficientStorage(f"the S3 store refused {name} ({_code(error)})") from error
            raise

    def _get(self, plan_id: str, name: str, **kwargs: str) -> dict[str, Any]:
        try:
            answer: dict[str, Any] = self.client.get_object(Bucket=self.bucket, Key=self.key(plan_id, name), **kwargs)
        except ClientError as error:
            if _code(error) in NOT_FOUND:
                raise NotFound(f"plan {plan_id} has no artifact {name!r} (yet)") from None
            raise
        return answer

    def get(self, plan_id: str, name: str) -> bytes:
        body = self._get(plan_id, name)["Body"]
        try:
            data: bytes = body.read()
        finally:
            body.close()
        return data

    def _head(self, plan_id: str, name: str) -> dict[str, Any] | None:
        try:
            answer: dict[str, Any] = self.client.head_object(Bucket=self.bucket, Key=self.key(plan_id, name))
        except ClientError as error:
            if _code(error) in NOT_FOUND:
                return None
            raise
        return answer

    def exists(self, plan_id: str, name: str) -> bool:
        return self._head(plan_id, name) is not None

    def stat(self, plan_id: str, name: str) -> ArtifactStat:
        head = self._head(plan_id, name)
        if head is None:
            raise NotFound(f"plan {plan_id} has no artifact {name!r} (yet)")
        return ArtifactStat(
            size=int(head["ContentLength"]), modified=head["LastModified"].timestamp(), etag=str(head["ETag"])
        )

    def read_from(self, plan_id: str, name: str, start: int = 0) -> IO[bytes]:
        # An empty object has no byte 0 to start a range at (416): read it whole.
        body: IO[bytes] = self._get(plan_id, name, **({"Range": f"bytes={start}-"} if start else {}))["Body"]
        return body

    def download_url(self, plan_id: str, name: str) -> str | None:
        if self.presign_ttl_s is None:
            return None
        url: str = self.client.generate_presigned_url(
            "get_object", Params={"Bucket": self.bucket, "Key": self.key(plan_id, name)}, ExpiresIn=self.presign_ttl_s
        )
        return url

    def _keys(self, prefix: str) -> Iterator[str]:
        for page in self.client.get_paginator("list_objects_v2").paginate(Bucket=self.bucket, Prefix=prefix):
            for item in page.get("Contents", []):
                yield item["Key"]

    def names(self, plan_id: str) -> list[str]:
        folder = self._folder(plan_id)
        return sorted(key.removeprefix(folder) for key in self._keys(folder))

    def lock(self, plan_id: str) -> AbstractContextManager[None]:
        return plan_lock(self.redis, check_plan_id(plan_id), self.lock_ttl_s)

    def free_bytes(self) -> int | None:
        return None

    def delete_plan(self, plan_id: str) -> None:
        folder = self._folder(plan_id)
        keys = list(self._keys(folder))
        for start in range(0, len(keys), DELETE_BATCH):
            batch = [{"Key": key} for key in keys[start : start + DELETE_BATCH]]
            self.client.delete_objects(Bucket=self.bucket, Delete={"Objects": batch, "Quiet": True})
        for page in self.client.get_paginator("list_multipart_uploads").paginate(Bucket=self.bucket, Prefix=folder):
            for upload in page.get("Uploads", []):
                self.client.abort_multipart_upload(Bucket=self.bucket, Key=upload["Key"], UploadId=upload["UploadId"])

    def plan_ids(self) -> list[str]:
        ids = []
        pages = self.client.get_paginator("list_objects_v2").paginate(
            Bucket=self.bucket, Prefix=self.root, Delimiter="/"
        )
        for page in pages:
            for common in page.get("CommonPrefixes", []):
                plan_id = common["Prefix"].removeprefix(self.root).rstrip("/")
                if PLAN_ID.fullmatch(plan_id):
                    ids.append(plan_id)
        return sorted(ids)
