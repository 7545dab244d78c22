"""The whole chain on stub plans: the stub planner's video (through H.264), MediaPipe extraction, then execution on
each robot with its default calibration (no calibration in the request, as `make demo` runs it). The commands must
reach the plan well enough to succeed, stay within the joint limits, and their forward kinematics must follow the
aligned wrist path within the residuals the IK report gives."""

from collections.abc import Callable, Iterator
from functools import cache

import cv2
import pytest

from cli.main import EXAMPLE_IMAGE, EXAMPLE_INSTRUCTION, EXAMPLE_SEED
from services.executor.errors import ExecutionFailed
from services.executor.execute import execute
from services.executor.model import load_robot
from services.executor.robots import PROFILES
from services.extractor.pipeline import Extractor
from services.planner.backends.base import FPS, StageInput
from services.planner.backends.stub.backend import StubBackend
from services.planner.seeds import stage_seed
from shared.geometry import default_intrinsics
from shared.schemas.commands import ExecutionRequest
from shared.schemas.common import Intrinsics
from shared.schemas.trajectory import HandTrajectory
from shared.settings import get_settings
from shared.video import encode_mp4
from tests.executor.command_checks import check_follows_aligned_path, check_limits
from tests.extractor.stub_stages import make_stages

STAGES = ((0, 1), (1, 1), (1, 2), (2, 1), (3, 1), (6, 1))
"""(seed, stage) pairs: five reach-grasp-lift stages and one place-release-retreat stage (seed 1's second), about
1.5 s of rendering and extraction each. Seed 6's lift, on the Panda, reaches every waypoint on a path that folds
link 5 into link 1 at the profile's first placement; another placement reaches 96% of them clear of collisions,
which the executor must keep."""

RELEASE_SEEDS = frozenset(seed for seed, stage in STAGES if stage == 2)

Trajectories = Callable[[int, int], HandTrajectory]


@pytest.fixture(scope="module")
def trajectories() -> Iterator[Trajectories]:
    """The extracted trajectory of a (seed, stage), rendered and extracted once for the module."""
    extractor = Extractor(get_settings().hand_model)

    @cache
    def extracted(seed: int, stage: int) -> HandTrajectory:
        stub = make_stages(seed, with_release=seed in RELEASE_SEEDS)[stage - 1]
        return extractor.extract(stub.video, stub.truth.intrinsics)

    yield extracted
    extractor.close()


NOT_EXECUTED = {
    (3, 1, "g1_inspire"): "89.8% of its waypoints within the G1's reach, 90% needed (on some CPUs)",
    (3, 1, "franka_panda"): "21 of 358 command points self-collide (panda_link1/panda_link5, -20.3 mm; on some CPUs)",
    (6, 1, "g1_inspire"): "73.5% of its waypoints within the G1's reach, 90% needed (on a Zen 3)",
}
"""Cases the default calibration may not execute, by the CPU MediaPipe runs on (its XNNPACK kernels differ by
instruction set, and so do its landmarks a little): on the machine of the second session of 2026-12-18 the G1 fell
short of reach and the Panda's lift folded link 5 into link 1; on the Zen CPU of the third, both executed. The
Panda's case was seen before the path search kept a clear placement over one that reaches more waypoints and
collides, and not since. Not strict for that reason; any failure other than ExecutionFailed (a limit, the path, a
collision with the table) still fails them."""


def _cases() -> list[object]:
    return [
        pytest.param(
            seed,
            stage,
            robot,
            marks=pytest.mark.xfail(reason=NOT_EXECUTED[key], raises=ExecutionFailed, strict=False)
            if (key := (seed, stage, robot)) in NOT_EXECUTED
            else (),
        )
        for seed, stage in STAGES
        for robot in sorted(PROFILES)
    ]


@pytest.mark.parametrize("seed, stage, robot_name", _cases())
def test_stub_plan_commands_follow_the_aligned_wrist_path(
    trajectories: Trajectories, seed: int, stage: int, robot_name: str
) -> None:
    trajectory = trajectories(seed, stage)
    robot = load_robot(robot_name)
    commands = execute(ExecutionRequest(trajectory=trajectory, robot=robot_name))  # raises ExecutionFailed below 0.9
    assert commands.status == "succeeded" and commands.calibration_source == "profile"
    assert commands.collisions.colliding_points == 0 and commands.collisions.table_height_source == "profile"
    check_limits(robot, commands, None)
    check_follows_aligned_path(robot, trajectory, commands)


@pytest.mark.parametrize("instruction", [EXAMPLE_INSTRUCTION, "pick up the cup"])  # `lvp demo`'s, compose_test's
def test_the_demo_plan_executes_on_the_panda_with_its_default_calibration(instruction: str) -> None:
    """`make demo` and the compose test plan the example image with EXAMPLE_SEED and the default intrinsics."""
    image = cv2.cvtColor(cv2.imread(str(EXAMPLE_IMAGE)), cv2.COLOR_BGR2RGB)
    stage = StageInput(
        stage=1,
        num_stages=1,
        instruction=instruction,
        image=image,
        history=None,
        seed=stage_seed(EXAMPLE_SEED, 1),
        steps=40,
        text_guidance=2.0,
        history_guidance=1.5,
        previous_state={},
        intrinsics=Intrinsics(**default_intrinsics(image.shape[1], image.shape[0])),
    )
    out = StubBackend().generate(stage, lambda fraction: None)
    extractor = Extractor(get_settings().hand_model)
    try:
        trajectory = extractor.extract(encode_mp4(out.frames, FPS), None)
    finally:
        extractor.close()
    commands = execute(ExecutionRequest(trajectory=trajectory, robot="franka_panda"))
    assert commands.status == "succeeded"
