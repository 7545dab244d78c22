"""The robot replay: the commanded robot rendered from the plan's camera over the plan's frames.

For every video frame, the commands are interpolated at the frame's time (arm joints and the gripper width or hand
motors), Pinocchio places the URDF's visual meshes (`services.executor.visual_meshes`) in the robot frame R, and
pyrender draws them with the camera of the first frame C0: pose from the calibration the executor used
(`p_R = M p_C0 + t`, so the camera sits at t looking along M's third column), the trajectory's intrinsics. C0
serves every frame: the extractor measures camera motion only as a flag and a direction, without a metric path.

Rendering runs headless on EGL (Mesa's software rasteriser where no GPU is present), with a simple headlight
shader and no multisampling (see below), so that a frame takes tens of milliseconds on one core.
"""

import os
from typing import Any

# PyOpenGL picks its platform at import; pyrender imports it. EGL renders without a display.
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import pyrender
import pyrender.renderer
import trimesh
from OpenGL import GL
from pyrender.shader_program import ShaderProgramCache

from services.executor.body import RobotBody, load_body
from services.executor.exports.plan_data import commanded_at
from services.executor.visual_meshes import robot_meshes
from shared.schemas.commands import RobotCommands
from shared.schemas.common import Intrinsics

OPENCV_TO_OPENGL = np.diag([1.0, -1.0, -1.0, 1.0])
"""OpenCV camera axes (x right, y down, z forward) to OpenGL's (x right, y up, z backward)."""

Z_NEAR, Z_FAR = 0.02, 20.0  # m
AMBIENT = 0.35  # share of a surface's colour lit without the headlight
HEADLIGHT_SHADER = Path(__file__).resolve().parent / "shaders" / "headlight.frag"


def _single_sample(target: int, samples: int, internal_format: int, width: int, height: int) -> None:
    GL.glRenderbufferStorageMultisample(target, 0, internal_format, width, height)


# pyrender hard-codes 4x multisampling of its frame buffer; on a software rasteriser that doubles a frame's time,
# for edges that the H.264 encoding blurs anyway. Only this process (an executor worker) renders with pyrender.
pyrender.renderer.glRenderbufferStorageMultisample = _single_sample


class _HeadlightShaders(ShaderProgramCache):
    """pyrender's shaders, with HEADLIGHT_SHADER for lit meshes (an absolute path wins in os.path.join)."""

    def get_program(
        self,
        vertex_shader: str,
        fragment_shader: str,
        geometry_shader: str | None = None,
        defines: dict[str, Any] | None = None,
    ) -> object:
        if fragment_shader == "mesh.frag":
            fragment_shader = str(HEADLIGHT_SHADER)
        return super().get_program(vertex_shader, fragment_shader, geometry_shader, defines)


def camera_pose(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """The pyrender (OpenGL) camera pose in R of the C0 camera for a calibration p_R = rotation p_C0 + translation."""
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = rotation, translation
    return pose @ OPENCV_TO_OPENGL


@dataclass
class RobotRenderer:
    """Draws one robot from one camera; owns a GL context (one per thread)."""

    body: RobotBody
    width: int
    height: int
    intrinsics: Intrinsics
    camera_in_r: np.ndarray  # 4x4, OpenGL camera pose in R (camera_pose)

    def __post_init__(self) -> None:
        self.scene = pyrender.Scene(bg_color=[0.0, 0.0, 0.0, 0.0], ambient_light=[AMBIENT] * 3)
        k = self.intrinsics
        camera = pyrender.IntrinsicsCamera(k.fx, k.fy, k.cx, k.cy, znear=Z_NEAR, zfar=Z_FAR)
        self.scene.add(camera, pose=self.camera_in_r)
        # Visuals on the fixed rest of the robot (joint 0: a G1's legs, torso, other arm) never move: they become one
        # mesh, placed once, because pyrender's cost per draw call (set from Python) is a frame's largest.
        objects = self.body.visual.geometryObjects
        fixed = [
            m.copy().apply_transform(objects[i].placement.homogeneous)
            for i, (_, meshes) in enumerate(robot_meshes(self.body.profile.name))
            if objects[i].parentJoint == 0
            for m in meshes
        ]
        if fixed:
            self.scene.add(pyrender.Mesh.from_trimesh(trimesh.util.concatenate(fixed), smooth=False))
        self.moving = [i for i in range(len(objects)) if objects[i].parentJoint != 0]
        self.names = [objects[i].name for i in self.moving]
        self.nodes: list[list[pyrender.Node]] = [
            [
                self.scene.add(pyrender.Mesh.from_trimesh(mesh, smooth=False))
                for mesh in robot_meshes(self.body.profile.name)[i][1]
            ]
            for i in self.moving
        ]
        self._data = self.body.model.createData()
        self._visual_data = pin.GeometryData(self.body.visual)
        self._renderer = pyrender.OffscreenRenderer(self.width, self.height)
        self._renderer._renderer._program_cache = _HeadlightShaders()  # before the first frame compiles any

    def pose(self, q: np.ndarray) -> None:
        """Place every visual for body configuration q."""
        pin.forwardKinematics(self.body.model, self._data, q)
        pin.updateGeometryPlacements(self.body.model, self._data, self.body.visual, self._visual_data)
        for nodes, i in zip(self.nodes, self.moving):
            matrix = self._visual_data.oMg[i].homogeneous
            for node in nodes:
                self.scene.set_pose(node, matrix)

    def render(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """RGBA uint8 (H, W, 4; alpha 0 where no robot) and depth (H, W; m along the optical axis, 0: none)."""
        self.pose(q)
        colour, depth = self._renderer.render(self.scene, flags=pyrender.RenderFlags.RGBA)
        return colour, depth

    def segment(self, q: np.ndarray, geometry_names: set[str]) -> np.ndarray:
        """Mask (H, W) of the pixels that the named moving visuals cover (the others are not drawn in it)."""
        self.pose(q)
        colours = {
            node: (255, 255, 255)
            for name, nodes in zip(self.names, self.nodes)
            if name in geometry_names
            for node in nodes
        }
        mask, _ = self._renderer.render(self.scene, flags=pyrender.RenderFlags.SEG, seg_node_map=colours)
        return mask[..., 0] > 127

    def close(self) -> None:
        self._renderer.delete()


def configurations(body: RobotBody, commands: RobotCommands, times: np.ndarray) -> np.ndarray:
    """Body configurations (T, nq) at video times (s) (the lead-in from initial_q is not drawn)."""
    arm, ee = commanded_at(commands, times)
    return np.array([body.configuration(a, e) for a, e in zip(arm, ee)])


def composite(frame: np.ndarray, robot: np.ndarray) -> np.ndarray:
    """The robot's RGBA render over an RGB frame (both uint8)."""
    alpha = robot[..., 3:4].astype(np.float32) / 255
    return (robot[..., :3] * alpha + frame * (1 - alpha)).round().astype(np.uint8)


def renderer_for(commands: RobotCommands, intrinsics: Intrinsics, width: int, height: int) -> RobotRenderer:
    calibration = commands.calibration
    pose = camera_pose(np.array(calibration.rotation), np.array(calibration.translation))
    return RobotRenderer(load_body(commands.robot), width, height, intrinsics, pose)


def render_replay(
    frames: np.ndarray,
    times: np.ndarray,
    commands: RobotCommands,
    intrinsics: Intrinsics,
    on_frame: Callable[[float], None] = lambda fraction: None,
) -> tuple[np.ndarray, np.ndarray]:
    """The replay (T, H, W, 3): the robot over every frame; and side by side (T, H, 2W, 3): frame | replay.
    `frames` are the plan's RGB frames at video `times` (s), `intrinsics` in their pixels; `on_frame` gets the
    fraction done after each frame (progress and cancel)."""
    height, width = frames.shape[1:3]
    renderer = renderer_for(commands, intrinsics, width, height)
    try:
        qs = configurations(renderer.body, commands, times)
        replay = np.empty_like(frames)
        for i, (frame, q) in enumerate(zip(frames, qs)):
            replay[i] = composite(frame, renderer.render(q)[0])
            on_frame((i + 1) / len(frames))
    finally:
        renderer.close()
    return replay, np.concatenate([frames, replay], axis=2)
