"""POST /v1/plans stores the plan and enqueues its whole job chain (no workers running here)."""

import base64

import httpx
from redis import Redis
from rq.job import Job, JobStatus
from rq.serializers import JSONSerializer

from tests.images import scene


def submit(api: httpx.Client, stages: int, **fields: str) -> httpx.Response:
    parts = [("image", ("scene.jpg", scene(), "image/jpeg"))]
    parts += [("instruction", (None, f"stage {k}")) for k in range(1, stages + 1)]
    parts += [(k, (None, v)) for k, v in fields.items()]
    return api.post("/v1/plans", files=parts)


def test_post_answers_202_with_location(api: httpx.Client) -> None:
    response = submit(api, 1, seed="7", history_frames="5")
    assert response.status_code == 202, response.text
    plan = response.json()
    assert response.headers["location"] == f"/v1/plans/{plan['id']}"
    assert int(response.headers["retry-after"]) > 0
    assert plan["status"] == "queued" and plan["phase"] == "queued" and plan["progress"] == 0
    assert plan["options"]["seed"] == 7 and plan["options"]["history_frames"] == 5
    assert plan["links"]["input.png"] == f"/v1/plans/{plan['id']}/artifacts/input.png"
    image = api.get(plan["links"]["input.png"])
    assert image.headers["content-type"] == "image/png" and image.content.startswith(b"\x89PNG")


def test_chain_is_enqueued_with_dependencies(api: httpx.Client, redis: Redis) -> None:
    plan = submit(api, 3).json()
    jobs = [Job.fetch(f"{plan['id']}-planner-{k}", connection=redis, serializer=JSONSerializer) for k in (1, 2, 3)]
    assert [j.get_status() for j in jobs] == [JobStatus.QUEUED, JobStatus.DEFERRED, JobStatus.DEFERRED]
    assert jobs[1].dependency_ids == [jobs[0].id] and jobs[2].dependency_ids == [jobs[1].id]
    assert all(j.func_name == "services.planner.jobs.run_stage" for j in jobs)
    assert jobs[2].args == [plan["id"], "planner-3"]
    assert redis.llen("rq:queue:planner") == 1


def test_json_body_with_data_uri(api: httpx.Client) -> None:
    body = {
        "image": "data:image/jpeg;base64," + base64.b64encode(scene()).decode(),
        "instruction": ["open the drawer", "put the cup in"],
        "robot": "none",
        "intrinsics": {"fx": 500, "fy": 500, "cx": 320, "cy": 240},
    }
    response = api.post("/v1/plans", json=body)
    assert response.status_code == 202, response.text
    plan = response.json()
    assert plan["instructions"] == body["instruction"] and plan["num_stages"] == 2


def test_data_uri_wrapped_or_unpadded_is_read(api: httpx.Client) -> None:
    image = scene()
    encoded = base64.b64encode(image).decode()
    assert len(encoded) % 4 == 0 and encoded.endswith("=")  # else the unpadded case below would test nothing
    for payload in (base64.encodebytes(image).decode(), encoded.rstrip("="), encoded.replace("A", "A\r\n", 3)):
        response = api.post("/v1/plans", json={"image": "data:image/jpeg;base64," + payload, "instruction": "x"})
        assert response.status_code == 202, response.text
    urlsafe = base64.urlsafe_b64encode(image).decode()
    assert "-" in urlsafe or "_" in urlsafe
    response = api.post("/v1/plans", json={"image": "data:image/jpeg;base64," + urlsafe, "instruction": "x"})
    assert response.status_code == 422
    assert "the data URI's base64 payload is malformed: '" in response.json()["detail"]


def test_queued_plan_cancels_and_its_jobs_never_start(api: httpx.Client, redis: Redis) -> None:
    plan = submit(api, 2).json()
    response = api.post(f"/v1/plans/{plan['id']}/cancel")
    assert response.status_code == 202
    assert response.json()["status"] == "canceled"
    assert all(s["status"] == "canceled" for s in response.json()["stages"])
    for k in (1, 2):
        job = Job.fetch(f"{plan['id']}-planner-{k}", connection=redis, serializer=JSONSerializer)
        assert job.get_status() == JobStatus.CANCELED
    assert redis.llen("rq:queue:planner") == 0
    assert api.post(f"/v1/plans/{plan['id']}/cancel").status_code == 409


def test_list_is_newest_first_with_cursor_and_per_owner(api: httpx.Client, gateway) -> None:
    ids = [submit(api, 1).json()["id"] for _ in range(3)]
    first = api.get("/v1/plans", params={"limit": 2}).json()
    assert [p["id"] for p in first["items"]] == ids[::-1][:2]
    second = api.get("/v1/plans", params={"limit": 2, "cursor": first["next_cursor"]}).json()
    assert [p["id"] for p in second["items"]] == [ids[0]] and second["next_cursor"] is None
    other = httpx.get(f"{gateway.url}/v1/plans", headers={"Authorization": "Bearer test-key-2"}).json()
    assert other["items"] == []
    assert (
        httpx.get(f"{gateway.url}/v1/plans/{ids[0]}", headers={"Authorization": "Bearer test-key-2"}).status_code == 404
    )
