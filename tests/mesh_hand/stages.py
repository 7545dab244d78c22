"""Mesh hand stages: `make_mesh_stages(seed, size, with_release)` -> the same StubStage records as the stub
planner's (`tests.extractor.stub_stages`), H.264 video, truth and first-frame depth, from the second test hand.

A seed fixes the scene (background, skin tone, light, object, table view, camera path) and the motion (approach
direction `seed % 4`, camera still / pan / shake by `seed % 3`); the hand size only changes the hand, so the three
percentiles of one seed show the same task. Stage 1 reaches, grasps and lifts; stage 2 (with `with_release`)
continues from its last frame: place, release, retreat. Rendered videos are cached under the repository's
`.cache/mesh_hand/`, keyed by the parameters and a hash of this package's source and of shared/video.py (the
encoder's settings change the videos' bytes).
"""

import hashlib
import os
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from shared import video as shared_video
from shared.schemas.common import Intrinsics
from shared.schemas.stage import HandTruth
from tests.extractor.stub_stages import StubStage
from tests.mesh_hand.anatomy import HAND_LENGTH_MM, HandDimensions, HandSize, hand_dimensions
from tests.mesh_hand.camera_path import CameraMotion, camera_path
from tests.mesh_hand.kinematics import HandPose, pose_hand
from tests.mesh_hand.mesh import HandMeshes, Surface, build_hand_meshes, posed_hand
from tests.mesh_hand.motion import (
    APPROACHES,
    CLOSED_NARROW,
    CLOSED_WIDE,
    FRAMES,
    Approach,
    HandPath,
    Table,
    grasp_rotation,
    place_release,
    reach_grasp_lift,
)
from tests.mesh_hand.renderer import Look, render
from tests.mesh_hand.scene import HeldObject, background, held_object, light_direction, look, view_background
from tests.mesh_hand.truth import depth_png, hand_truth

WIDTH, HEIGHT, FPS = 832, 480, 16.0
MESH_INTRINSICS = Intrinsics(fx=610.0, fy=610.0, cx=409.0, cy=246.0)
"""The mesh hand's camera: a 69-degree lens with the principal point off centre, unlike the stub's camera."""
CAMERA_MOTIONS: tuple[CameraMotion, ...] = ("still", "pan", "shake")
SIZES: tuple[HandSize, ...] = tuple(HAND_LENGTH_MM)
IN_VIEW_MARGIN_PX = 12
"""Every keypoint of every frame stays this far inside the image."""
LAYOUT_TRIES = 50
PINCH_CLEARANCE = 0.55
"""Share of the index fingertip's radius (per side) the object is narrower than the closed aperture, so that the
finger pads rest on its faces instead of inside them."""
CACHE = Path(__file__).resolve().parents[2] / ".cache" / "mesh_hand"


@dataclass(frozen=True)
class Layout:
    """One seed's scene and motion, in the scene frame S."""

    approach: Approach
    table: Table
    closed: HandPose
    stage1: HandPath
    stage2: HandPath
    object_in_hand: np.ndarray
    """4x4 pose of the object in the hand frame while held."""
    held: HeldObject
    close_frame: int
    open_frame: int


def _project(points: np.ndarray) -> np.ndarray:
    k = MESH_INTRINSICS
    return np.stack(
        [k.fx * points[..., 0] / points[..., 2] + k.cx, k.fy * points[..., 1] / points[..., 2] + k.cy], axis=-1
    )


def _layout(rng: np.random.Generator, dims: HandDimensions, approach: Approach) -> Layout:
    table = Table(pitch_deg=rng.uniform(25, 40))
    closed = CLOSED_NARROW.blend(CLOSED_WIDE, rng.uniform())
    pinch = pose_hand(dims, closed).keypoints
    k = MESH_INTRINSICS
    depth = rng.uniform(0.4, 0.5)
    # The hand trails its approach, and its fingers hang below the pinch when they come from the left (the back
    # of a right hand faces the camera there), above it from the right: the pinch sits where all of that fits.
    u_lean, v_mid = {
        "from_left": (1.0, 285),
        "from_right": (-1.0, 330),
        "from_far_left": (0.5, 300),
        "from_far_right": (-0.5, 320),
    }[approach]
    u, v = WIDTH / 2 + u_lean * 100 + rng.uniform(-50, 50), v_mid + rng.uniform(-20, 20)
    target = depth * np.array([(u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0])
    grasp = grasp_rotation(table, approach, rng.uniform(15, 35), target / np.linalg.norm(target), rng.uniform(-25, 25))
    middle = (pinch[4] + pinch[8]) / 2
    grasp_wrist = target - grasp.apply(middle)
    heading = grasp.apply([0, 1, 0]) * [1, 0, 1]
    start = -heading / np.linalg.norm(heading) * rng.uniform(0.08, 0.13) + table.up * rng.uniform(0.03, 0.06)
    close_frame = int(rng.integers(24, 31))
    stage1 = reach_grasp_lift(grasp_wrist, grasp, start, table, close_frame, rng)
    open_frame = int(rng.integers(20, 27))
    retreat = -heading / np.linalg.norm(heading) * 0.08 + table.up * 0.04
    stage2 = place_release(stage1, table, retreat, open_frame)
    # The object's x is the pinch axis, its z as near the table's up as that allows.
    x = grasp.apply(pinch[8] - pinch[4])
    x /= np.linalg.norm(x)
    z = table.up - np.dot(table.up, x) * x
    z /= np.linalg.norm(z)
    object_s = np.eye(4)
    object_s[:3, :3], object_s[:3, 3] = np.stack([x, np.cross(z, x), z], axis=1), target
    hand_s = stage1.matrices()[close_frame]
    width = np.linalg.norm(pinch[8] - pinch[4]) - 2 * PINCH_CLEARANCE * dims.finger_radius["index"]
    return Layout(
        approach,
        table,
        closed,
        stage1,
        stage2,
        np.linalg.inv(hand_s) @ object_s,
        held_object(rng, width),
        close_frame,
        open_frame,
    )


def _in_view(dims: HandDimensions, layout: Layout, cameras: Rotation) -> bool:
    for path, offset in ((layout.stage1, 0), (layout.stage2, FRAMES)):
        for i, (pose, hand) in enumerate(zip(path.poses(layout.closed), path.matrices())):
            k = pose_hand(dims, pose).keypoints @ hand[:3, :3].T + hand[:3, 3]
            uv = _project(cameras[offset + i].inv().apply(k))
            if (
                uv.min() < IN_VIEW_MARGIN_PX
                or uv[:, 0].max() > WIDTH - IN_VIEW_MARGIN_PX
                or uv[:, 1].max() > HEIGHT - IN_VIEW_MARGIN_PX
            ):
                return False
    return True


def _object_poses(layout: Layout, stage: int) -> np.ndarray:
    """(T, 4, 4) object poses in S: resting before the grasp and after the release, in the hand while held."""
    path = layout.stage1 if stage == 1 else layout.stage2
    hands = path.matrices()
    held = hands @ layout.object_in_hand
    if stage == 1:
        rest = held[layout.close_frame]
        return np.array([rest if i < layout.close_frame else held[i] for i in range(FRAMES)])
    rest = held[layout.open_frame - 1]
    return np.array([held[i] if i < layout.open_frame else rest for i in range(FRAMES)])


def _render_stage(
    seed: int,
    dims: HandDimensions,
    meshes: HandMeshes,
    layout: Layout,
    stage: int,
    cameras: Rotation,
    texture: np.ndarray,
    scene_look: Look,
) -> StubStage:
    path = layout.stage1 if stage == 1 else layout.stage2
    objects = _object_poses(layout, stage)
    frames, keypoints, depth = [], [], None
    for i, (pose, hand) in enumerate(zip(path.poses(layout.closed), path.matrices())):
        state = pose_hand(dims, pose)
        keypoints.append(state.keypoints @ hand[:3, :3].T + hand[:3, 3])
        to_camera = np.eye(4)
        to_camera[:3, :3] = cameras[i].inv().as_matrix()
        hand_surface = posed_hand(meshes, dims, state, to_camera @ hand)
        scene = Surface.join([hand_surface, layout.held.surface.moved(to_camera @ objects[i])])
        view = view_background(texture, MESH_INTRINSICS, cameras[i], WIDTH, HEIGHT)
        frame = render(
            scene,
            len(hand_surface.faces),
            MESH_INTRINSICS,
            view,
            replace(scene_look, light=cameras[i].inv().apply(scene_look.light)),
        )
        frames.append(frame.rgb)
        if i == 0:
            depth = frame.hand_depth
    truth = hand_truth(
        stage,
        FPS,
        WIDTH,
        HEIGHT,
        MESH_INTRINSICS,
        np.stack(keypoints),
        cameras,
        path.closure,
        f"mesh-hand/{'reach-grasp-lift' if stage == 1 else 'place-release'}/{layout.approach}/{layout.held.kind}",
    )
    return StubStage(seed, stage, shared_video.encode_mp4(np.stack(frames), FPS), truth, depth_png(depth))


def render_mesh_stages(seed: int, size: HandSize, with_release: bool) -> list[StubStage]:
    """Render (no cache) stage 1 of `seed` and, with `with_release`, stage 2."""
    rng = np.random.default_rng(seed)
    dims = hand_dimensions(size)
    approach = APPROACHES[seed % len(APPROACHES)]
    motion = CAMERA_MOTIONS[seed % len(CAMERA_MOTIONS)]
    for _ in range(LAYOUT_TRIES):
        # A draw is kept only if every hand size stays in view, so that the sizes of one seed share their scene.
        state = rng.bit_generator.state
        fits = []
        for other in SIZES:
            rng.bit_generator.state = state
            layout = _layout(rng, hand_dimensions(other), approach)
            first = camera_path(motion, FRAMES, rng)
            cameras = Rotation.concatenate([first, camera_path(motion, FRAMES, rng, start=first[-1])])
            fits.append(_in_view(hand_dimensions(other), layout, cameras))
            if other == size:
                chosen = layout, cameras, rng.bit_generator.state
        if all(fits):
            layout, cameras, rng.bit_generator.state = chosen
            break
    else:
        raise RuntimeError(f"no layout of seed {seed} keeps every hand size in view in {LAYOUT_TRIES} tries")
    texture = background(rng, WIDTH, HEIGHT)
    scene_look = look(rng, light_direction(rng, layout.table.up))
    meshes = build_hand_meshes(dims)
    return [
        _render_stage(
            seed, dims, meshes, layout, stage, cameras[(stage - 1) * FRAMES : stage * FRAMES], texture, scene_look
        )
        for stage in ((1, 2) if with_release else (1,))
    ]


def _source_hash() -> str:
    digest = hashlib.sha256()
    sources = [p for p in Path(__file__).parent.glob("*.py") if not p.name.startswith(("test_", "conftest"))]
    for path in sorted(sources) + [Path(shared_video.__file__)]:
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def _write(path: Path, data: bytes) -> None:
    with tempfile.NamedTemporaryFile(dir=path.parent, delete=False) as tmp:
        tmp.write(data)
    os.replace(tmp.name, path)


def make_mesh_stages(seed: int, size: HandSize = "p50", with_release: bool = False) -> list[StubStage]:
    """Stage 1 of `seed` with a `size` percentile hand and, with `with_release`, stage 2 continuing it; from the
    cache when this package's source has not changed since they were rendered."""
    folder = CACHE / f"{_source_hash()}-{seed}-{size}"
    wanted = (1, 2) if with_release else (1,)
    names = [(folder / f"{n}.truth.json", folder / f"{n}.mp4", folder / f"{n}.depth.png") for n in wanted]
    if all(p.is_file() for triple in names for p in triple):
        return [
            StubStage(
                seed, n, video.read_bytes(), HandTruth.model_validate_json(truth.read_bytes()), depth.read_bytes()
            )
            for n, (truth, video, depth) in zip(wanted, names)
        ]
    stages = render_mesh_stages(seed, size, with_release)
    folder.mkdir(parents=True, exist_ok=True)
    for stage, (truth, video, depth) in zip(stages, names):
        _write(video, stage.video)
        _write(depth, stage.depth_png)
        # The truth goes last: its presence marks a complete entry.
        _write(truth, stage.truth.model_dump_json(by_alias=True).encode())
    return stages
