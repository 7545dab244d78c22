"""A whole plan on the S3 store: the stack's gateway and workers (processes) share only Redis and the bucket; the
plan succeeds, every artifact downloads through the gateway with the manifest's sha256, the objects in S3 are the
ones the manifest lists, its export is served from S3, and nothing was written to a local artifact folder."""

import hashlib
from pathlib import Path

import httpx
from redis import Redis

from cli.stack import Stack, free_port
from shared.s3_store import S3Store
from shared.schemas.manifest import Manifest
from shared.settings import Settings
from tests.conftest import API_KEY
from tests.s3 import s3_settings
from tests.test_faults import check_manifest
from tests.test_plans_e2e import submit, wait


def test_a_plan_runs_on_the_s3_store(redis: Redis, redis_url: str, tmp_path: Path) -> None:
    settings = s3_settings(Settings(redis_url=redis_url))
    assert settings.s3_endpoint_url is not None
    env = {
        "LVP_REDIS_URL": redis_url,
        "LVP_STORE": settings.store,
        "LVP_S3_ENDPOINT_URL": settings.s3_endpoint_url,
        "LVP_S3_REGION": settings.s3_region,
        "LVP_API_KEYS": API_KEY,
        "LVP_JOB_RETRIES": "1",
    }
    store = S3Store.from_settings(settings, redis)
    with (
        Stack(env=env, port=free_port(), data=tmp_path) as stack,
        httpx.Client(base_url=stack.url, headers={"Authorization": f"Bearer {API_KEY}"}, timeout=60) as client,
    ):
        plan = wait(client, submit(client, ["pick up the cup"], seed="3")["id"], timeout_s=300)  # executes on the Panda
        assert plan["status"] == "succeeded", plan
        check_manifest(client, plan)
        manifest = Manifest.model_validate_json(store.get(plan["id"], "manifest.json"))
        assert sorted(store.names(plan["id"])) == sorted([a.name for a in manifest.artifacts] + ["manifest.json"])
        for entry in manifest.artifacts:
            assert hashlib.sha256(store.get(plan["id"], entry.name)).hexdigest() == entry.sha256, entry.name
        export = client.get(f"/v1/plans/{plan['id']}/export", params={"format": "mcap"})
        assert export.status_code == 200 and export.content == store.get(plan["id"], "exports/plan.mcap")
    assert not list(tmp_path.rglob("*.mp4")), "an artifact was written to a local folder"
    store.delete_plan(plan["id"])
