"""The S3 server the S3 tests run against: radosgw, started by `scripts/s3_test_server.sh start` (CI's .ci/run does),
which prints the `LVP_TEST_S3_*` variables naming it. Without them the S3 tests skip, saying so; with
`LVP_REQUIRE_S3` set (CI) they fail instead."""

import os
import uuid

import pytest

from shared.settings import Settings


def s3_endpoint() -> str:
    """The test S3 server's endpoint URL; skips (or fails, under LVP_REQUIRE_S3) the test when there is none."""
    endpoint = os.environ.get("LVP_TEST_S3_ENDPOINT")
    if endpoint:
        return endpoint
    reason = "no S3 server: LVP_TEST_S3_ENDPOINT is unset (`scripts/s3_test_server.sh start` prints it)"
    if os.environ.get("LVP_REQUIRE_S3"):
        pytest.fail(f"LVP_REQUIRE_S3 is set but {reason}")
    pytest.skip(reason)


def s3_settings(settings: Settings, **update: object) -> Settings:
    """`settings` with the store on the test server's bucket, under a prefix of its own."""
    endpoint = s3_endpoint()
    bucket = os.environ.get("LVP_TEST_S3_BUCKET", "lvp-test")
    return settings.model_copy(
        update={
            "store": f"s3://{bucket}/test-{uuid.uuid4().hex[:12]}",
            "s3_endpoint_url": endpoint,
            "s3_region": os.environ.get("LVP_TEST_S3_REGION", "us-east-1"),
            **update,
        }
    )
