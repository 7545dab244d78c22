"""The extractor's core: a video of a hand in, `HandTrajectory` (lvp.hand_trajectory/v1) out.

    Extractor.extract
      1. decode the video and check the inputs (intrinsics, depth map, hand side)
      2. track the hand with MediaPipe                          keypoints.HandKeypointDetector
         and the background                                     camera_motion.track_background
      3. fit the articulated hand to every frame's keypoints:   lifting.lift (hand_fit, closure_levels,
         meters in the camera frame, the wrist rotation (palm     depth_fit)
         frame), which frames the model explains (measured);
         the closed hand's depth levelled to the open hand's,
         then each frame's the median of its neighbours'
      4. the camera's motion, poses rotated into C0              camera_motion.camera_poses
      5. rotations as quaternions                               orientation
      6. fill missing frames and outlying rotations, causal     smoothing
         Savitzky-Golay
      7. retarget to the Inspire hand and to a gripper          retarget_hand, retarget_gripper
      8. assemble the document                                  assemble.build_trajectory

Everything heavy (the MediaPipe model, the Pinocchio hand) is built once per Extractor; a worker keeps one.
"""

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from services.extractor import camera_motion, orientation, smoothing
from services.extractor.assemble import (
    IntrinsicsSource,
    Reconstruction,
    build_trajectory,
)
from services.extractor.closure_levels import Closures
from services.extractor.keypoints import HandKeypointDetector, HandTrack, mirrored_frames
from services.extractor.lifting import LiftConfig, camera_matrix, decode_depth_png, lift, palm_sizes
from services.extractor.retarget_gripper import GraspCandidateSource, grasp_events, retarget_gripper
from services.extractor.retarget_hand import InspireRetargeter, RetargetConfig
from services.extractor.smoothing import SmoothingConfig
from shared.errors import InvalidInput, StageFailed
from shared.geometry import INDEX_TIP, THUMB_TIP, default_intrinsics, intrinsics_problem
from shared.schemas.common import HandSide, Intrinsics
from shared.schemas.trajectory import HandTrajectory
from shared.video import FRAME_BUDGET_BYTES, decode_frames, probe, working_size

ProgressCallback = Callable[[float], None]
"""Called with the extraction's progress in 0..1 between frames; may raise to stop (shared.errors.JobCanceled)."""

TRACKING_SHARE = 0.85
"""Share of the progress the MediaPipe pass accounts for (the rest takes a few percent of the time)."""


@dataclass(frozen=True)
class Observation:
    """A video as MediaPipe and the background tracker saw it: everything that does not depend on intrinsics."""

    fps: float
    width: int
    height: int
    hand: HandSide
    track: HandTrack
    background: camera_motion.BackgroundTracks


@dataclass(frozen=True)
class ExtractorConfig:
    smoothing: SmoothingConfig = field(default_factory=SmoothingConfig)
    lift: LiftConfig = field(default_factory=LiftConfig)
    retarget: RetargetConfig = field(default_factory=RetargetConfig)
    frame_budget_bytes: int = FRAME_BUDGET_BYTES
    """Decoded frames held at most: a video whose frames take more is decoded at a reduced size (working_size)."""


class Extractor:
    """Holds the MediaPipe hand landmarker and the Inspire hand model; `extract` runs once per video."""

    def __init__(self, hand_model: Path, config: ExtractorConfig = ExtractorConfig()) -> None:
        if not hand_model.is_file():
            raise FileNotFoundError(
                f"hand landmarker bundle {hand_model} is missing: run `python -m "
                "services.extractor.hand_model` (make setup) once"
            )
        self.config = config
        self.detector = HandKeypointDetector(hand_model)
        self.detector.warm_up()
        self.retargeter = InspireRetargeter(config.retarget)

    def close(self) -> None:
        self.detector.close()

    def extract(
        self,
        video: bytes | np.ndarray,
        intrinsics: Intrinsics | None = None,
        intrinsics_source: IntrinsicsSource | None = None,
        depth_png: bytes | None = None,
        hand: HandSide = "right",
        fps: float | None = None,
        on_progress: ProgressCallback | None = None,
        grasp_candidates: GraspCandidateSource | None = None,
    ) -> HandTrajectory:
        """Extract the `hand` hand's trajectory from an MP4 (bytes) or RGB uint8 frames (T, H, W, 3).

        intrinsics: pinhole intrinsics in pixels of these frames (for a plan: the planner frame's, already mapped
        through the resize/crop); None assumes shared.geometry.default_intrinsics and records "default".
        depth_png: optional 16-bit PNG of the first frame's depth in millimetres (0 = unknown).
        fps: frame rate; read from the MP4 when None, required for frames.
        """
        frames, fps, size = self._decode(video, fps)
        width, height = size
        k, source = self._intrinsics(intrinsics, intrinsics_source, width, height)
        depth = decode_depth_png(depth_png, (height, width)) if depth_png is not None else None
        observation = self.observe(frames, fps, hand, on_progress, size)
        return self.reconstruct(observation, k, source, depth, grasp_candidates)

    def observe(
        self,
        frames: np.ndarray,
        fps: float,
        hand: HandSide,
        on_progress: ProgressCallback | None = None,
        size: tuple[int, int] | None = None,
    ) -> Observation:
        """Steps 2 and the tracking half of 4: what does not depend on intrinsics or depth. `size` is the video's
        own (width, height) where the frames were decoded smaller (working_size): the observation is in its
        pixels."""
        if hand not in ("right", "left"):
            raise InvalidInput(f"hand must be 'right' or 'left', got {hand!r}")
        count = len(frames)
        done = 0.0

        def frame_done(i: int) -> None:
            # The forward pass sets the pace; a second pass over frames already read holds the progress where it
            # is, and still gives a cancel its chance to stop the job.
            nonlocal done
            done = max(done, TRACKING_SHARE * (i + 1) / count)
            if on_progress is not None:
                on_progress(done)

        track = self.detector.track(frames, fps, hand, frame_done)
        if not track.detected.any():
            raise StageFailed(f"no {hand} hand was found in any of the video's {count} frames", frames=count)
        background = camera_motion.track_background(frames, track.uv, fps)
        width, height = frames.shape[2], frames.shape[1]
        own_width, own_height = size or (width, height)
        if (own_width, own_height) != (width, height):
            # MediaPipe's keypoints are fractions of the frame it saw, the same fractions of the video's own.
            track = replace(track, uv=track.uv * np.array([own_width / width, own_height / height]))
            background = replace(background, scale=background.scale * width / own_width)
        return Observation(fps, own_width, own_height, hand, track, background)

    def reconstruct(
        self,
        observation: Observation,
        k: Intrinsics,
        intrinsics_source: IntrinsicsSource,
        depth_m: np.ndarray | None = None,
        grasp_candidates: GraspCandidateSource | None = None,
    ) -> HandTrajectory:
        """Steps 3-8 for an observed video with intrinsics `k` (pixels of its frames) and optionally the first
        frame's depth (H, W) in meters."""
        o, track, hand, fps = observation, observation.track, observation.hand, observation.fps
        count = track.frames
        kmat = camera_matrix(k.fx, k.fy, k.cx, k.cy)
        # Every closure, at any speed: it shrinks MediaPipe's hand whether or not it is a grasp.
        mirrored = mirrored_frames(track)
        seen = _aperture_frames(track.detected, mirrored)
        _, closures = grasp_events(_image_aperture_ratio(track, seen), np.zeros(count), fps, seen)
        lifted = lift(track, kmat, hand, fps, depth_m, self.config.lift, Closures(closures, fps))
        motion = camera_motion.camera_poses(o.background, kmat)
        measured = lifted.measured
        if not measured.any():
            raise StageFailed(
                f"the {hand} hand was found in {int(track.detected.sum())} of {count} frames but the "
                "hand model explained its keypoints in none of them",
                frames=count,
            )
        # Camera translation has no scale without per-frame depth: poses are rotated into C0 only.
        keypoints_c0 = np.einsum("tij,tkj->tki", motion.rotations, lifted.keypoints)
        config = self.config.smoothing
        filled = smoothing.fill_positions(keypoints_c0.reshape(count, -1), measured)
        keypoints = smoothing.causal_savgol(filled, config).reshape(-1, 21, 3)
        quaternions = np.zeros((count, 4))
        rotations_c0 = np.einsum("tij,tjk->tik", motion.rotations[measured], lifted.rotations[measured])
        quaternions[measured] = orientation.quaternions_wxyz(rotations_c0)
        rotation_kept = smoothing.rotation_inliers(quaternions, measured)
        quaternions = smoothing.smooth_rotations(smoothing.fill_rotations(quaternions, rotation_kept), config)
        palm = orientation.rotation_matrices(quaternions)
        human = _mirrored(keypoints, hand)
        dexterous = self.retargeter.retarget(human, orientation.palm_rotations(human))
        speed = _wrist_speed(keypoints, fps)
        seen = _aperture_frames(measured, mirrored)
        ratio = _image_aperture_ratio(track, seen)
        gripper = retarget_gripper(keypoints, palm, speed, ratio, lifted.palm_size_m, hand, fps, grasp_candidates, seen)
        return build_trajectory(
            Reconstruction(
                fps=fps,
                width=o.width,
                height=o.height,
                intrinsics=k,
                intrinsics_source=intrinsics_source,
                hand=hand,
                track=track,
                measured=measured,
                keypoints_c0=keypoints,
                quaternions_wxyz=quaternions,
                lifted=lifted,
                camera=motion,
                dexterous=dexterous,
                gripper=gripper,
            )
        )

    def _decode(self, video: bytes | np.ndarray, fps: float | None) -> tuple[np.ndarray, float, tuple[int, int]]:
        """The frames (at working_size for a video file), the frame rate and the video's own (width, height)."""
        if isinstance(video, (bytes, bytearray, memoryview)):
            data = bytes(video)
            info = probe(data)
            rate: float | None = fps or info.fps
            size = (info.width, info.height)
            reduced = working_size(*size, info.frames, self.config.frame_budget_bytes)
            frames = decode_frames(data, size=reduced, info=info)
        else:
            frames, rate = np.asarray(video), fps
            if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
                raise InvalidInput(f"frames must be (T, H, W, 3) uint8 RGB, got {frames.shape} {frames.dtype}")
            size = (frames.shape[2], frames.shape[1])
        if rate is None or not np.isfinite(rate) or rate <= 0:
            raise InvalidInput(f"the video's frame rate must be a positive number, got {rate}")
        return frames, float(rate), size

    @staticmethod
    def _intrinsics(
        intrinsics: Intrinsics | None, source: IntrinsicsSource | None, width: int, height: int
    ) -> tuple[Intrinsics, IntrinsicsSource]:
        if intrinsics is None:
            return Intrinsics(**default_intrinsics(width, height)), "default"
        problem = intrinsics_problem(intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy, width, height)
        if problem is not None:
            raise InvalidInput(f"intrinsics: {problem}")
        return intrinsics, source or "request"


def _aperture_frames(measured: np.ndarray, mirrored: np.ndarray) -> np.ndarray:
    """The `measured` frames (T,) whose thumb and index tips are the hand's: not `mirrored` (T,), a mirrored read,
    which puts them on either side of the little finger (keypoints.mirrored_frames). Such frames still place the
    hand (its size and palm in the image are about right) and their aperture is filled in from the others; where
    every measured frame is a mirrored read, those are all there is."""
    kept = measured & ~mirrored
    return kept if kept.any() else measured


def _image_aperture_ratio(track: HandTrack, measured: np.ndarray) -> np.ndarray:
    """Thumb-index tip distance over palm size, both measured in the image, per frame (filled over gaps).

    MediaPipe's 2D landmarks of a closed hand are far more reliable than its depth ordering of the fingertips, and
    the ratio of two lengths of one hand in one image does not depend on how far away the hand is."""
    ratio = np.linalg.norm(track.uv[:, INDEX_TIP] - track.uv[:, THUMB_TIP], axis=-1) / palm_sizes(track.uv)
    return smoothing.fill_positions(ratio[:, None], measured)[:, 0]


def _wrist_speed(keypoints: np.ndarray, fps: float) -> np.ndarray:
    """(T,) the wrist's speed, meters per second, of keypoints (T, 21, 3) at `fps`; a one-frame video's is 0."""
    if len(keypoints) < 2:
        return np.zeros(len(keypoints))
    return np.linalg.norm(np.gradient(keypoints[:, 0], axis=0), axis=1) * fps


def _mirrored(keypoints: np.ndarray, hand: HandSide) -> np.ndarray:
    """A left hand mirrored (x -> -x) into a right hand, which the Inspire right-hand model can follow."""
    return keypoints if hand == "right" else keypoints * np.array([-1.0, 1.0, 1.0])
