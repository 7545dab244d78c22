"""The manifest lists every artifact a plan has, whatever its status: a plan that fails on reachability keeps
its commands document downloadable and listed."""

import json

import httpx

from cli.stack import Stack
from tests.conftest import API_KEY
from tests.test_faults import check_manifest
from tests.test_plans_e2e import submit, wait

FAR_AWAY = {"rotation": [[0, 0, 1], [-1, 0, 0], [0, -1, 0]], "translation": [3.0, 0.0, 0.4]}


def test_a_failed_plan_lists_every_artifact_it_has(stack: Stack) -> None:
    client = httpx.Client(base_url=stack.url, headers={"Authorization": f"Bearer {API_KEY}"}, timeout=30)
    plan = wait(client, submit(client, ["pick up the cup"], calibration=json.dumps(FAR_AWAY))["id"])
    assert plan["status"] == "failed" and plan["execution"]["status"] == "failed", plan
    manifest = client.get(plan["links"]["manifest.json"]).json()
    assert {"input.png", "video.mp4", "trajectory.json", "commands.json"} <= {a["name"] for a in manifest["artifacts"]}
    check_manifest(client, plan)
    commands = client.get(f"/v1/plans/{plan['id']}/commands")
    assert commands.status_code == 200 and commands.json()["schema"] == "lvp.robot_commands/v1"
