"""A 2-stage plan on the `lvp` backend through the local stack: the tiny real model (random weights, saved in the
original LVP layout) loaded by a planner worker process, the test Redis and store, real HTTP, and the production
frame of 832 x 480 x 49.

The stack runs the gateway and the planner worker only. A random-weight model draws no hand, so the extractor that
follows the stages would rightly fail the plan ("no right hand was found"), after spending as much CPU time on
MediaPipe as the two stages took; the extractor has its own tests. The plan is done here once both stages are."""

import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from cli.stack import SERVICES, Stack, free_port
from shared.settings import Settings
from shared.video import probe
from tests.conftest import API_KEY, settings_env
from tests.planner.lvp.tiny import TRANSFORMER, VAE, build_models, save_original_layout, write_configs
from tests.test_plans_e2e import submit

# The 32 x 32 tests' VAE spends ~10 CPU-seconds per latent frame at 832 x 480 (its full-resolution level runs
# PyTorch's unfused 3-D convolution and a channel-wise RMS norm over 400k pixels), over 2 minutes a stage. Folding
# 4 x 4 pixels into channels (diffusers' `patch_size`, which Wan 2.2's VAE uses) runs every level at 1/16 the
# pixels, with 1 base channel: ~0.25 s per latent frame. Its latents are 15 x 26, which the transformer takes in
# 1 x 2 patches (26 = 2 x 13 and 15 is odd): 13 x 15 x 13 = 2535 tokens.
VAE_832X480 = {
    **VAE,
    "base_dim": 1,
    "patch_size": 4,
    "in_channels": 3 * 4 * 4,
    "out_channels": 3 * 4 * 4,
    "scale_factor_spatial": 8 * 4,
}
TRANSFORMER_832X480 = {**TRANSFORMER, "patch_size": [1, 1, 2]}
HISTORY = 5
STAGES_TIMEOUT_S = 240
"""About 20 s on a 2-core machine; generous because other work may load it."""


def lvp_stack_with(settings: Settings, tmp_path: Path, names: tuple[str, ...]) -> Stack:
    """The stack of services `names`, its planner worker on the `lvp` backend, on the CPU, loading the tiny model."""
    model_dir = save_original_layout(build_models(0, TRANSFORMER_832X480, VAE_832X480), tmp_path / "model")
    config_dir = write_configs(tmp_path / "config", TRANSFORMER_832X480, VAE_832X480)
    env = settings_env(settings) | {
        "LVP_PLANNER_BACKEND": "lvp",
        "LVP_MODEL_DIR": str(model_dir),
        "LVP_MODEL_CONFIG_DIR": str(config_dir),
        "LVP_PLANNER_DEVICE": "cpu",
        "LVP_PLANNER_DTYPE": "float32",
        "OMP_NUM_THREADS": "1",  # as conftest.py sets for this process: tiny models lose time to thread handoffs
    }
    services = {name: SERVICES[name] for name in names}
    return Stack(env=env, port=free_port(), data=tmp_path / "stack", services=services)


@pytest.fixture
def lvp_stack(settings: Settings, tmp_path: Path) -> Iterator[Stack]:
    with lvp_stack_with(settings, tmp_path, ("gateway", "planner")) as running:
        yield running


@pytest.fixture
def lvp_extractor_stack(settings: Settings, tmp_path: Path) -> Iterator[Stack]:
    """With an extractor worker too, which extracts (and scores) the candidates of a best-of-N plan."""
    with lvp_stack_with(settings, tmp_path, ("gateway", "planner", "extractor")) as running:
        yield running


def wait_for_stages(client: httpx.Client, plan_id: str) -> dict:
    """The plan once its planner stages are all done (and their candidates chosen) or it has ended; polled
    slowly, so that the gateway leaves the CPU to the planner."""
    deadline = time.monotonic() + STAGES_TIMEOUT_S
    while True:
        plan = client.get(f"/v1/plans/{plan_id}").json()
        if plan["status"] in ("succeeded", "failed", "canceled") or (
            all(stage["status"] == "succeeded" for stage in plan["stages"])
            and all(stage["chosen"] for stage in plan["candidates"])
        ):
            return plan
        assert time.monotonic() < deadline, f"stages not done after {STAGES_TIMEOUT_S} s: {plan['stages']}"
        time.sleep(0.5)


def test_two_stage_plan_through_the_queue_yields_an_h264_video(lvp_stack: Stack) -> None:
    with httpx.Client(base_url=lvp_stack.url, headers={"Authorization": f"Bearer {API_KEY}"}, timeout=30) as client:
        submitted = submit(
            client,
            ["a hand picks up the cup", "moves it left"],
            robot="none",
            steps="2",
            history_frames=str(HISTORY),
            seed="3",
        )
        plan = wait_for_stages(client, submitted["id"])
        assert [stage["status"] for stage in plan["stages"]] == ["succeeded", "succeeded"], plan["error"]
        assert plan["status"] == "running" and plan["extraction"]["status"] == "queued"  # no extractor worker here
        assert [stage["backend"] for stage in plan["stages"]] == ["lvp", "lvp"]
        assert plan["backends"] == {"planner": "lvp"}

        info = probe(client.get(plan["links"]["video"]).content)
        assert (info.frames, info.width, info.height, info.codec, info.profile, info.pix_fmt) == (
            49 + (49 - HISTORY),
            832,
            480,
            "h264",
            "High",
            "yuv420p",
        )
        for k, (history, first_frame) in enumerate([(0, 0), (HISTORY, 49)], start=1):
            stage = client.get(f"/v1/plans/{plan['id']}/artifacts/stages/{k}/stage.json").json()
            assert (
                stage["backend"],
                stage["frames"],
                stage["history_frames"],
                stage["first_frame"],
                stage["steps"],
            ) == ("lvp", 49, history, first_frame, 2)
            assert probe(client.get(f"/v1/plans/{plan['id']}/artifacts/stages/{k}/video.mp4").content).frames == 49
        assert stage["backend_state"] == {"history_frames": HISTORY}


def test_best_of_three_two_stage_plan_on_the_tiny_model(lvp_extractor_stack: Stack) -> None:
    """Candidates as a batch of the tiny model; each extracted by the extractor worker. A random-weight model
    draws no hand, so every candidate scores 0 with the reason, the first is chosen (ties go to the lowest index),
    and the plan's own extraction of the chosen chain then fails the plan for the same reason."""
    with httpx.Client(
        base_url=lvp_extractor_stack.url, headers={"Authorization": f"Bearer {API_KEY}"}, timeout=30
    ) as client:
        submitted = submit(
            client,
            ["a hand picks up the cup", "moves it left"],
            robot="none",
            steps="1",
            history_frames=str(HISTORY),
            seed="3",
            samples="3",
        )
        plan = wait_for_stages(client, submitted["id"])
        root = f"/v1/plans/{plan['id']}"
        assert [stage["chosen"] for stage in plan["candidates"]] == [1, 1], plan["error"]
        for stage in plan["candidates"]:
            k = stage["stage"]
            scores = [candidate["score"] for candidate in stage["candidates"]]
            assert [s["score"] for s in scores] == [0.0, 0.0, 0.0]
            assert all("no right hand was found" in s["problem"] for s in scores)
            assert len({s["seed"] for s in scores}) == 3
            videos = [client.get(c["links"]["video"]).content for c in stage["candidates"]]
            assert len(set(videos)) == 3 and all(probe(v).frames == 49 for v in videos)
            assert client.get(f"{root}/artifacts/stages/{k}/video.mp4").content == videos[0]
            for i in (1, 2, 3):
                history = client.get(f"{root}/artifacts/stages/{k}/candidates/{i}/history.safetensors")
                assert history.status_code == 200 and len(history.content) > HISTORY * 480 * 832 * 3 * 4
        assert probe(client.get(plan["links"]["video"]).content).frames == 49 + 49 - HISTORY
