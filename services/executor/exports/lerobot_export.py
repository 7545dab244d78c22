"""A plan as a one-episode LeRobot dataset (codebase version v3.0), packed as a tar archive.

Layout: `meta/info.json`, `meta/stats.json`, `meta/tasks.parquet`, `meta/episodes/chunk-000/file-000.parquet`,
`data/chunk-000/file-000.parquet`, `videos/observation.images.camera/chunk-000/file-000.mp4` (the plan's H.264
video). One row per video frame, at the video's fps:
- `observation.state`: the commanded arm joints (rad) and end effector (gripper width in m, or the 6 Inspire
  motor commands, 1 open) at the frame's time;
- `action`: the same one frame later (the last frame holds), what the robot is sent next.
"""

import io
import json
import tarfile
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from services.executor.exports.plan_data import PlanData, commanded_at
from shared.schemas.commands import GripperCommands

CODEBASE_VERSION = "v3.0"
VIDEO_KEY = "observation.images.camera"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
CHUNKS_SIZE = 1000


def state_names(plan: PlanData) -> list[str]:
    commands = plan.commands
    if isinstance(commands.end_effector, GripperCommands):
        return [*commands.joint_names, "gripper_width"]
    return [*commands.joint_names, *(f"{m}_command" for m in commands.end_effector.motor_names)]


def _vector(dim: int, names: list[str]) -> dict[str, Any]:
    return {"dtype": "float32", "shape": [dim], "names": names}


def _scalar(dtype: str) -> dict[str, Any]:
    return {"dtype": dtype, "shape": [1], "names": None}


def _info(plan: PlanData, names: list[str]) -> dict[str, Any]:
    t = plan.trajectory
    height, width = plan.frames.shape[1:3]
    return {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": plan.commands.robot,
        "total_episodes": 1,
        "total_frames": len(plan.frames),
        "total_tasks": 1,
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 500,
        "fps": t.fps,
        "splits": {"train": "0:1"},
        "data_path": DATA_PATH,
        "video_path": VIDEO_PATH,
        "features": {
            "observation.state": _vector(len(names), names),
            "action": _vector(len(names), names),
            VIDEO_KEY: {
                "dtype": "video",
                "shape": [height, width, 3],
                "names": ["height", "width", "channels"],
                "info": {
                    "video.height": height,
                    "video.width": width,
                    "video.codec": "h264",
                    "video.pix_fmt": "yuv420p",
                    "video.is_depth_map": False,
                    "video.fps": t.fps,
                    "video.channels": 3,
                    "has_audio": False,
                },
            },
            "timestamp": _scalar("float32"),
            "frame_index": _scalar("int64"),
            "episode_index": _scalar("int64"),
            "index": _scalar("int64"),
            "task_index": _scalar("int64"),
        },
    }


def _stats(values: np.ndarray) -> dict[str, Any]:
    return {
        "min": values.min(axis=0).tolist(),
        "max": values.max(axis=0).tolist(),
        "mean": values.mean(axis=0).tolist(),
        "std": values.std(axis=0).tolist(),
        "count": [len(values)],
    }


def _parquet(table: pa.Table) -> bytes:
    out = io.BytesIO()
    pq.write_table(table, out)
    return out.getvalue()


def _vectors(values: np.ndarray) -> pa.Array:
    return pa.array(values.astype(np.float32).tolist(), type=pa.list_(pa.float32(), values.shape[1]))


def dataset_files(plan: PlanData, task: str) -> dict[str, bytes]:
    """The dataset's files by path."""
    arm, ee = commanded_at(plan.commands, plan.frame_times)
    state = np.concatenate([arm, ee], axis=1)
    action = np.concatenate([state[1:], state[-1:]])
    n = len(state)
    timestamps = plan.frame_times - plan.frame_times[0]
    frame_index = np.arange(n, dtype=np.int64)
    data = pa.table(
        {
            "observation.state": _vectors(state),
            "action": _vectors(action),
            "timestamp": pa.array(timestamps.astype(np.float32)),
            "frame_index": pa.array(frame_index),
            "episode_index": pa.array(np.zeros(n, dtype=np.int64)),
            "index": pa.array(frame_index),
            "task_index": pa.array(np.zeros(n, dtype=np.int64)),
        }
    )
    episodes = pa.table(
        {
            "episode_index": pa.array([0], pa.int64()),
            "tasks": pa.array([[task]], pa.list_(pa.string())),
            "length": pa.array([n], pa.int64()),
            "data/chunk_index": pa.array([0], pa.int64()),
            "data/file_index": pa.array([0], pa.int64()),
            "dataset_from_index": pa.array([0], pa.int64()),
            "dataset_to_index": pa.array([n], pa.int64()),
            f"videos/{VIDEO_KEY}/chunk_index": pa.array([0], pa.int64()),
            f"videos/{VIDEO_KEY}/file_index": pa.array([0], pa.int64()),
            f"videos/{VIDEO_KEY}/from_timestamp": pa.array([0.0], pa.float64()),
            f"videos/{VIDEO_KEY}/to_timestamp": pa.array([n / plan.trajectory.fps], pa.float64()),
            "meta/episodes/chunk_index": pa.array([0], pa.int64()),
            "meta/episodes/file_index": pa.array([0], pa.int64()),
        }
    )
    tasks = pa.table({"task_index": pa.array([0], pa.int64()), "task": pa.array([task], pa.string())})
    names = state_names(plan)
    stats = {
        "observation.state": _stats(state),
        "action": _stats(action),
        "timestamp": _stats(timestamps[:, None]),
        "frame_index": _stats(frame_index[:, None]),
    }
    return {
        "meta/info.json": json.dumps(_info(plan, names), indent=2).encode(),
        "meta/stats.json": json.dumps(stats, indent=2).encode(),
        "meta/tasks.parquet": _parquet(tasks),
        "meta/episodes/chunk-000/file-000.parquet": _parquet(episodes),
        DATA_PATH.format(chunk_index=0, file_index=0): _parquet(data),
        VIDEO_PATH.format(video_key=VIDEO_KEY, chunk_index=0, file_index=0): plan.video,
    }


def lerobot_tar(plan: PlanData, task: str) -> bytes:
    """The dataset as an uncompressed tar archive (MP4 and parquet are compressed already), under `<plan id>/`."""
    out = io.BytesIO()
    with tarfile.open(fileobj=out, mode="w") as tar:
        for path, data in dataset_files(plan, task).items():
            member = tarfile.TarInfo(f"{plan.plan_id}/{path}")
            member.size = len(data)
            member.mtime = plan.start_ns // 1_000_000_000
            tar.addfile(member, io.BytesIO(data))
    return out.getvalue()
