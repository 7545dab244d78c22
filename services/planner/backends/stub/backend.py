"""The CPU `stub` planner: a synthetic right hand that reaches, grasps, lifts and places, with its exact 3D truth.

Deterministic per (seed, stage, previous state): the same input gives bit-identical frames. Stage k + 1 starts
where stage k ended: its first h frames are the history it is given, its hand continues from the state.
"""

import numpy as np

from services.planner.backends.base import (
    FPS,
    FRAMES_PER_STAGE,
    HEIGHT,
    WIDTH,
    PlannerBackend,
    ProgressCallback,
    StageInput,
    StageOutput,
    unit_frames,
)
from services.planner.backends.stub.hand_model import HandGeometry, pose_hand
from services.planner.backends.stub.motion import Motion, MotionPlanner
from services.planner.backends.stub.renderer import CHUNK, HandRenderer
from services.planner.backends.stub.shading import SKINS, SLEEVES, Look
from services.planner.backends.stub.state import MAX_HISTORY, StubState, TailFrame
from services.planner.backends.stub.track import HandTrack
from services.planner.backends.stub.truth import DEPTH_PNG, TRUTH_JSON, depth_png, hand_truth, palm_quaternions
from shared.errors import InvalidInput


class StubBackend(PlannerBackend):
    name = "stub"

    def generate(self, inp: StageInput, on_progress: ProgressCallback) -> StageOutput:
        previous = self._check_inputs(inp)
        motion, history, look = self._plan_motion(inp, previous)
        track = HandTrack.concat([history, motion.track])
        hand = pose_hand(track.position, track.quaternion, track.closure)
        frames, depth = self._render(inp, hand, Look(SKINS[look[0]], SLEEVES[look[1]]), len(history), on_progress)
        reference = None if previous is None else np.asarray(previous.tail[-len(history)].palm_quaternion_wxyz)
        quaternions = palm_quaternions(hand.keypoints, reference)
        truth = hand_truth(
            inp.stage,
            FPS,
            WIDTH,
            HEIGHT,
            inp.intrinsics,
            hand.keypoints,
            quaternions,
            track.closure,
            motion.close_frames,
            motion.open_frames,
            motion.name,
        )
        state = StubState(
            skin=look[0],
            sleeve=look[1],
            holding=motion.holding,
            height=motion.height,
            tail=[
                TailFrame(
                    position=p.tolist(), quaternion_wxyz=q.tolist(), closure=float(c), palm_quaternion_wxyz=r.tolist()
                )
                for p, q, c, r in zip(track.position, track.quaternion, track.closure, quaternions)
            ][-MAX_HISTORY:],
        )
        return StageOutput(
            frames=frames,
            state=state.model_dump(mode="json"),
            artifacts={TRUTH_JSON: truth.model_dump_json(by_alias=True).encode(), DEPTH_PNG: depth_png(depth)},
            tail=unit_frames(frames[FRAMES_PER_STAGE - inp.keep_frames :]),
        )

    @staticmethod
    def _check_inputs(inp: StageInput) -> StubState | None:
        """The previous stage's state (None for a first stage), after checking the image and history."""
        if inp.image.shape != (HEIGHT, WIDTH, 3) or inp.image.dtype != np.uint8:
            raise InvalidInput(f"image must be ({HEIGHT}, {WIDTH}, 3) uint8, got {inp.image.shape} {inp.image.dtype}")
        if not 1 <= inp.keep_frames <= MAX_HISTORY:
            raise InvalidInput(f"keep_frames must be 1..{MAX_HISTORY}, got {inp.keep_frames}")
        if inp.history is None or len(inp.history) == 0:
            return None
        h = len(inp.history)
        if (
            inp.history.shape[1:] != (HEIGHT, WIDTH, 3)
            or inp.history.dtype not in (np.uint8, np.float32)
            or h > MAX_HISTORY
        ):
            raise InvalidInput(
                f"history must be (1..{MAX_HISTORY}, {HEIGHT}, {WIDTH}, 3) uint8 or float32, "
                f"got {inp.history.shape} {inp.history.dtype}"
            )
        if not inp.previous_state:
            raise InvalidInput("the stub backend continues a stage only from the state of a previous stub stage")
        try:
            previous = StubState.model_validate(inp.previous_state)
        except ValueError as exc:
            raise InvalidInput(f"previous_state is not a stub state: {exc}") from None
        if h > len(previous.tail):
            raise InvalidInput(f"history has {h} frames but the previous stage kept only {len(previous.tail)}")
        return previous

    @staticmethod
    def _plan_motion(inp: StageInput, previous: StubState | None) -> tuple[Motion, HandTrack, tuple[int, int]]:
        """This stage's new motion, the poses of its history frames, and the look (skin and sleeve indices)."""
        rng = np.random.default_rng([inp.seed % 2**64, inp.stage])
        planner = MotionPlanner(inp.intrinsics, WIDTH, HEIGHT)
        if previous is None:
            look = int(rng.integers(len(SKINS))), int(rng.integers(len(SLEEVES)))
            return planner.plan(rng, 0, None, False, 0.0), HandTrack.empty(), look
        tail = previous.tail[-len(inp.history) :]  # type: ignore[arg-type]
        history = HandTrack(
            np.array([f.position for f in tail]),
            np.array([f.quaternion_wxyz for f in tail]),
            np.array([f.closure for f in tail]),
        )
        start = history.key(len(history) - 1, len(history) - 1)
        motion = planner.plan(rng, len(history), start, previous.holding, previous.height)
        return motion, history, (previous.skin, previous.sleeve)

    @staticmethod
    def _render(
        inp: StageInput, hand: HandGeometry, look: Look, h: int, on_progress: ProgressCallback
    ) -> tuple[np.ndarray, np.ndarray]:
        """All frames (history copied, the rest drawn over the image) and the depth (m) of frame 0."""
        renderer = HandRenderer(inp.intrinsics, WIDTH, HEIGHT)
        frames = np.empty((FRAMES_PER_STAGE, HEIGHT, WIDTH, 3), np.uint8)
        if h:
            assert inp.history is not None
            # The stub draws in 8 bits: a float history (levels / 255) rounds back to the levels exactly.
            frames[:h] = np.round(unit_frames(inp.history) * 255.0).astype(np.uint8)
        frames[h:] = inp.image
        for start in range(0, FRAMES_PER_STAGE, CHUNK):
            times = range(max(start, h), min(start + CHUNK, FRAMES_PER_STAGE))
            if times:
                renderer.render(frames[times.start : times.stop], hand, times, look)
            for i in range(start, min(start + CHUNK, FRAMES_PER_STAGE)):
                on_progress((i + 1) / FRAMES_PER_STAGE)
        # Frame 0 of a later stage repeats the previous stage's drawing over the same image.
        return frames, renderer.depth(hand, 0, look)
