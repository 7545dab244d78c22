"""The MCAP export read back with the mcap reader and its ROS 2 decoder: topics, schemas, message counts and
contents, timestamps."""

import io

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from PIL import Image

from services.executor.exports.mcap_export import TOPICS, mcap_bytes
from tests.executor.export_plans import small_plan
from tests.executor.fk_trajectories import FRONT_CAMERA

SCHEMAS = {
    TOPICS["arm"]: "trajectory_msgs/msg/JointTrajectory",
    TOPICS["hand"]: "trajectory_msgs/msg/JointTrajectory",
    TOPICS["wrist"]: "geometry_msgs/msg/PoseStamped",
    TOPICS["image"]: "sensor_msgs/msg/CompressedImage",
    TOPICS["tf"]: "tf2_msgs/msg/TFMessage",
}


@pytest.mark.parametrize("robot_name, hand_joints", [("franka_panda", 2), ("g1_inspire", 12)])
def test_mcap_reads_back_with_ros2_schemas_and_plan_timestamps(robot_name: str, hand_joints: int) -> None:
    plan = small_plan(robot_name)
    reader = make_reader(io.BytesIO(mcap_bytes(plan)), decoder_factories=[DecoderFactory()])
    messages: dict[str, list] = {}
    for schema, channel, message, decoded in reader.iter_decoded_messages():
        assert schema.encoding == "ros2msg" and schema.name == SCHEMAS[channel.topic]
        assert channel.message_encoding == "cdr"
        messages.setdefault(channel.topic, []).append((message, decoded))
    assert set(messages) == set(SCHEMAS)
    commands, start = plan.commands, plan.start_ns
    ((message, arm),) = messages[TOPICS["arm"]]
    assert list(arm.joint_names) == commands.joint_names and len(arm.points) == len(commands.points)
    assert message.log_time == start and arm.header.frame_id == commands.description.base_frame
    last = arm.points[-1]
    assert last.time_from_start.sec + last.time_from_start.nanosec * 1e-9 == pytest.approx(
        commands.points[-1].time_from_start, abs=1e-9
    )
    assert np.allclose(last.positions, commands.points[-1].positions)
    ((_, hand),) = messages[TOPICS["hand"]]
    assert len(hand.joint_names) == hand_joints and len(hand.points) == len(commands.points)
    wrist = messages[TOPICS["wrist"]]
    assert len(wrist) == len(plan.trajectory.frames)
    m, t = np.array(FRONT_CAMERA.rotation), np.array(FRONT_CAMERA.translation)
    for (message, pose), frame in zip(wrist, plan.trajectory.frames):
        assert message.log_time == start + round(frame.t * 1e9)
        assert pose.header.stamp.sec * 10**9 + pose.header.stamp.nanosec == message.log_time
        p = pose.pose.position
        assert np.allclose([p.x, p.y, p.z], m @ np.array(frame.wrist.position) + t)
    images = messages[TOPICS["image"]]
    assert len(images) == len(plan.frames)
    first = np.asarray(Image.open(io.BytesIO(bytes(images[0][1].data))))
    assert images[0][1].format == "jpeg" and first.shape == plan.frames[0].shape
    ((_, tf),) = messages[TOPICS["tf"]]
    transform = tf.transforms[0].transform
    assert tf.transforms[0].child_frame_id == "camera"
    assert np.allclose([transform.translation.x, transform.translation.y, transform.translation.z], t)
    summary = reader.get_summary()
    assert summary is not None and summary.statistics.message_count == sum(len(v) for v in messages.values())
