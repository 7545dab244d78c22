"""The LeRobot export read back with pyarrow against the published v3.0 layout (lerobot's own dataset class is not
used: the package depends on torch, whose PyPI build is CUDA's, several GB, for a separate environment): files,
info.json features, one row per video frame, state and action widths per robot, and the episode index."""

import io
import json
import tarfile

import numpy as np
import pyarrow.parquet as pq
import pytest

from services.executor.exports.lerobot_export import lerobot_tar
from shared.video import probe
from tests.executor.export_plans import small_plan

FILES = (
    "meta/info.json",
    "meta/stats.json",
    "meta/tasks.parquet",
    "meta/episodes/chunk-000/file-000.parquet",
    "data/chunk-000/file-000.parquet",
    "videos/observation.images.camera/chunk-000/file-000.mp4",
)


@pytest.mark.parametrize("robot_name, dim", [("franka_panda", 8), ("g1_inspire", 13)])
def test_lerobot_dataset_reads_back_in_the_v3_layout(robot_name: str, dim: int) -> None:
    plan = small_plan(robot_name)
    with tarfile.open(fileobj=io.BytesIO(lerobot_tar(plan, "pick up the cup"))) as tar:
        files = {
            m.name.split("/", 1)[1]: tar.extractfile(m).read()  # type: ignore[union-attr]
            for m in tar.getmembers()
        }
    assert set(files) == set(FILES)
    info = json.loads(files["meta/info.json"])
    n = len(plan.frames)
    assert info["codebase_version"] == "v3.0" and info["fps"] == plan.trajectory.fps
    assert info["total_frames"] == n and info["total_episodes"] == 1 and info["robot_type"] == robot_name
    features = info["features"]
    assert features["observation.state"]["shape"] == [dim] == features["action"]["shape"]
    assert len(features["observation.state"]["names"]) == dim
    assert features["observation.images.camera"]["dtype"] == "video"
    assert features["observation.images.camera"]["shape"] == list(plan.frames.shape[1:])
    data = pq.read_table(io.BytesIO(files["data/chunk-000/file-000.parquet"]))
    assert set(data.column_names) == {
        "observation.state",
        "action",
        "timestamp",
        "frame_index",
        "episode_index",
        "index",
        "task_index",
    }
    assert data.num_rows == n
    state = np.array(data.column("observation.state").to_pylist())
    action = np.array(data.column("action").to_pylist())
    assert state.shape == (n, dim) and np.allclose(action[:-1], state[1:]) and np.allclose(action[-1], state[-1])
    assert np.allclose(data.column("timestamp").to_numpy(), plan.frame_times - plan.frame_times[0], atol=1e-6)
    arm = np.array(plan.commands.points[-1].positions)
    assert np.allclose(state[-1, :7], arm, atol=1e-5)  # the last frame is the last point that follows the video
    episodes = pq.read_table(io.BytesIO(files["meta/episodes/chunk-000/file-000.parquet"])).to_pylist()
    assert episodes[0]["length"] == n and episodes[0]["tasks"] == ["pick up the cup"]
    assert episodes[0]["dataset_to_index"] == n
    tasks = pq.read_table(io.BytesIO(files["meta/tasks.parquet"])).to_pylist()
    assert tasks == [{"task_index": 0, "task": "pick up the cup"}]
    video = probe(files["videos/observation.images.camera/chunk-000/file-000.mp4"])
    assert video.frames == n and video.codec == "h264"
    stats = json.loads(files["meta/stats.json"])
    assert np.allclose(stats["observation.state"]["max"], state.max(axis=0), atol=1e-5)
