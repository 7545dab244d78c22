"""LvpBackend.generate on the tiny real model (loaded from the original layout), at 32 x 32 pixels."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from services.planner.backends.base import FRAMES_PER_STAGE, StageInput
from services.planner.backends.lvp.backend import LvpBackend, to_uint8
from services.planner.backends.lvp.text import TEXT_TOKENS, clean_prompt
from shared.errors import InvalidInput, JobCanceled
from shared.schemas.common import Intrinsics
from tests.planner.lvp.conftest import SIZE

IMAGE = np.random.default_rng(0).integers(0, 256, (SIZE, SIZE, 3), dtype=np.uint8)


def stage_input(
    stage: int = 1,
    history: np.ndarray | None = None,
    seed: int = 3,
    steps: int = 2,
    instruction: str = "a hand picks up the cup",
) -> StageInput:
    intrinsics = Intrinsics(fx=30.0, fy=30.0, cx=16.0, cy=16.0)
    return StageInput(
        stage=stage,
        num_stages=2,
        instruction=instruction,
        image=IMAGE,
        history=history,
        seed=seed,
        steps=steps,
        text_guidance=2.0,
        history_guidance=1.5,
        intrinsics=intrinsics,
    )


def test_stage_one_returns_49_frames_starting_with_the_image(backend: LvpBackend) -> None:
    progress: list[float] = []
    out = backend.generate(stage_input(), progress.append)
    assert out.frames.shape == (FRAMES_PER_STAGE, SIZE, SIZE, 3) and out.frames.dtype == np.uint8
    assert progress == [0.5, 1.0]
    reconstruction = backend.decode(backend.encode_video(IMAGE[None]))[0]
    np.testing.assert_array_equal(out.frames[0], reconstruction)


def test_extension_starts_with_the_history_reconstruction(backend: LvpBackend) -> None:
    first = backend.generate(stage_input(), lambda _: None).frames
    history = first[-5:]
    out = backend.generate(stage_input(stage=2, history=history, instruction="moves it left"), lambda _: None)
    assert out.frames.shape == (FRAMES_PER_STAGE, SIZE, SIZE, 3) and out.state == {"history_frames": 5}
    context = backend.encode_video(history)
    np.testing.assert_array_equal(out.frames[:5], backend.decode(context)[:5])


def test_same_seed_same_video_other_seed_different(backend: LvpBackend) -> None:
    first = backend.generate(stage_input(seed=11), lambda _: None).frames
    again = backend.generate(stage_input(seed=11), lambda _: None).frames
    other = backend.generate(stage_input(seed=12), lambda _: None).frames
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first[1:], other[1:])


def test_a_bfloat16_stage_runs_with_the_float32_modules_diffusers_keeps(original_dir: Path, config_dir: Path) -> None:
    """The GPU configuration's dtypes, on the CPU: a mixed bf16/fp32 transformer, bf16 encoders, fp32 VAE."""
    backend = LvpBackend.load(
        original_dir, config_dir=config_dir, device="cpu", dtype="bfloat16", width=SIZE, height=SIZE
    )
    assert backend.models.transformer.scale_shift_table.dtype == torch.float32
    out = backend.generate(stage_input(steps=1), lambda _: None)
    assert out.frames.shape == (FRAMES_PER_STAGE, SIZE, SIZE, 3)


def test_cancel_propagates(backend: LvpBackend) -> None:
    def cancel(_: float) -> None:
        raise JobCanceled("canceled")

    with pytest.raises(JobCanceled):
        backend.generate(stage_input(), cancel)


def test_bad_inputs_are_quoted(backend: LvpBackend) -> None:
    with pytest.raises(InvalidInput, match="history_frames must be 1, 5, 9, 13, 17 or 21 .* got 4"):
        backend.generate(stage_input(stage=2, history=np.zeros((4, SIZE, SIZE, 3), np.uint8)), lambda _: None)
    with pytest.raises(InvalidInput, match=r"image must be \(32, 32, 3\) uint8"):
        backend.generate(StageInput(**{**stage_input().__dict__, "image": IMAGE[:16]}), lambda _: None)


def test_text_embeddings_are_512_tokens_zero_after_the_prompt_and_cached(backend: LvpBackend) -> None:
    encoder = backend.text_encoder
    embedding, empty = encoder("a  hand opens the drawer "), encoder("")
    assert embedding.shape == empty.shape == (1, TEXT_TOKENS, 32)
    assert torch.all(embedding[0, 6:] == 0) and torch.all(embedding[0, :6].abs().sum(dim=1) > 0)
    assert torch.all(empty[0, 1:] == 0) and empty[0, 0].abs().sum() > 0
    calls: list[int] = []
    hook = encoder.model.register_forward_hook(lambda *_: calls.append(1))
    try:
        assert encoder("a  hand opens the drawer ") is embedding and encoder("") is empty
    finally:
        hook.remove()
    assert calls == []


def test_image_features_are_the_penultimate_clip_layer(backend: LvpBackend) -> None:
    layers = backend.models.image_encoder.vision_model.encoder.layers
    captured: list[torch.Tensor] = []
    hook = layers[-2].register_forward_hook(
        lambda _, __, out: captured.append(out[0] if isinstance(out, tuple) else out)
    )
    try:
        features = backend.image_encoder(IMAGE)
    finally:
        hook.remove()
    assert features.shape == (1, (SIZE // 8) ** 2 + 1, 24)
    assert torch.equal(features, captured[0])


def test_candidates_in_chunks_equal_each_candidate_alone(original_dir: Path, config_dir: Path) -> None:
    """Three seeds with at most two per forward: two chunks; each candidate is its seed's stage."""
    batched = LvpBackend.load(
        original_dir,
        config_dir=config_dir,
        device="cpu",
        dtype="float32",
        width=SIZE,
        height=SIZE,
        batch_guidance=True,
        max_batch=2,
    )
    progress: list[float] = []
    outs = batched.generate_candidates(replace(stage_input(), keep_frames=5), [3, 4, 5], progress.append)
    assert progress == [0.25, 0.5, 0.75, 1.0]
    for seed, out in zip([3, 4, 5], outs):
        alone = batched.generate(replace(stage_input(seed=seed), keep_frames=5), lambda _: None)
        assert out.tail is not None and alone.tail is not None and out.tail.shape == (5, SIZE, SIZE, 3)
        np.testing.assert_allclose(out.tail, alone.tail, rtol=0, atol=1e-5)
        np.testing.assert_array_equal(to_uint8(out.tail), out.frames[-5:])
    assert not np.allclose(outs[0].tail, outs[1].tail)  # type: ignore[arg-type]


def test_a_float_history_is_encoded_as_given(backend: LvpBackend) -> None:
    """The lossless hand-off: the float frames themselves are encoded, not an 8-bit rounding of them."""
    first = backend.generate(replace(stage_input(), keep_frames=5), lambda _: None)
    assert first.tail is not None and first.tail.dtype == np.float32
    assert not np.array_equal(first.tail, to_uint8(first.tail) / np.float32(255.0))
    out = backend.generate(stage_input(stage=2, history=first.tail, instruction="moves it left"), lambda _: None)
    np.testing.assert_array_equal(out.frames[:5], backend.decode(backend.encode_video(first.tail))[:5])
    assert not torch.equal(backend.encode_video(first.tail), backend.encode_video(to_uint8(first.tail)))


def test_prompts_are_cleaned_as_the_reference_tokenizer_does() -> None:
    assert (
        clean_prompt("  a hand  picks up the cafÃ© cup &amp;amp; the\n bowl ")
        == "a hand picks up the café cup & the bowl"
    )
    assert clean_prompt("pick &lt;b&gt;up&lt;/b&gt;") == "pick <b>up</b>"
