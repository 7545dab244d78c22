"""ROS 2 message definitions (the .msg text of the standard interfaces, dependencies appended as `ros2 bag`
records them), so that MCAP files carry their schemas and need no ROS install to write or read."""

SEPARATOR = "=" * 80

DEFINITIONS = {
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1",
    "geometry_msgs/Pose": "Point position\nQuaternion orientation",
    "geometry_msgs/PoseStamped": "std_msgs/Header header\nPose pose",
    "geometry_msgs/Transform": "Vector3 translation\nQuaternion rotation",
    "geometry_msgs/TransformStamped": "std_msgs/Header header\nstring child_frame_id\nTransform transform",
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms",
    "trajectory_msgs/JointTrajectoryPoint": (
        "float64[] positions\nfloat64[] velocities\nfloat64[] accelerations\nfloat64[] effort\n"
        "builtin_interfaces/Duration time_from_start"
    ),
    "trajectory_msgs/JointTrajectory": ("std_msgs/Header header\nstring[] joint_names\nJointTrajectoryPoint[] points"),
    "sensor_msgs/CompressedImage": "std_msgs/Header header\nstring format\nuint8[] data",
}

DEPENDENCIES = {
    "geometry_msgs/Pose": ("geometry_msgs/Point", "geometry_msgs/Quaternion"),
    "geometry_msgs/PoseStamped": ("std_msgs/Header", "geometry_msgs/Pose"),
    "geometry_msgs/Transform": ("geometry_msgs/Vector3", "geometry_msgs/Quaternion"),
    "geometry_msgs/TransformStamped": ("std_msgs/Header", "geometry_msgs/Transform"),
    "tf2_msgs/TFMessage": ("geometry_msgs/TransformStamped",),
    "trajectory_msgs/JointTrajectory": ("std_msgs/Header", "trajectory_msgs/JointTrajectoryPoint"),
    "sensor_msgs/CompressedImage": ("std_msgs/Header",),
}


def _closure(name: str) -> list[str]:
    out: list[str] = []
    for dependency in DEPENDENCIES.get(name, ()):
        for item in [dependency, *_closure(dependency)]:
            if item not in out:
                out.append(item)
    return out


def definition(name: str) -> str:
    """The full definition of `pkg/Type` with every type it uses, for Writer.register_msgdef("pkg/msg/Type")."""
    parts = [DEFINITIONS[name]]
    for dependency in _closure(name):
        parts.append(f"{SEPARATOR}\nMSG: {dependency}\n{DEFINITIONS[dependency]}")
    return "\n".join(parts)


def datatype(name: str) -> str:
    """`trajectory_msgs/JointTrajectory` -> `trajectory_msgs/msg/JointTrajectory`."""
    package, message = name.split("/")
    return f"{package}/msg/{message}"
