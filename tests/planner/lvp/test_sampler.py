"""The guidance loop with a stand-in transformer whose output is a known function of its inputs.

This is the one place a stand-in replaces the real transformer: it lets the tests count forwards and check
the combined prediction exactly."""

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from services.planner.backends.lvp.sampler import (
    SIGMA_MAX,
    Conditioning,
    DiffusionForcingSampler,
    Guidance,
    HistoryNoise,
    initial_latents,
    new_scheduler,
    set_timesteps,
)

FRAMES, HISTORY, HEIGHT, WIDTH, TEXT_TOKENS, TEXT_DIM = 5, 2, 4, 6, 512, 8


class StandIn(torch.nn.Module):
    """out = 0.5 * latents + 0.001 * (per-token timestep, painted back on its 2x2 patch) + mean(text),
    per batch element; records the batch size of every call."""

    def __init__(self) -> None:
        super().__init__()
        self.config = SimpleNamespace(in_channels=36, patch_size=(1, 2, 2))
        self.dtype = torch.float32
        self.calls: list[int] = []

    def forward(
        self,
        hidden_states: torch.Tensor,
        timestep: torch.Tensor,
        encoder_hidden_states: torch.Tensor,
        encoder_hidden_states_image: torch.Tensor,
        return_dict: bool,
    ) -> tuple[torch.Tensor]:
        assert not return_dict and encoder_hidden_states_image.shape[0] == hidden_states.shape[0]
        assert torch.all(hidden_states[:, 16:] == 0)
        self.calls.append(hidden_states.shape[0])
        return (known_output(hidden_states[:, :16], timestep, encoder_hidden_states),)


def known_output(latents: torch.Tensor, timestep: torch.Tensor, text: torch.Tensor) -> torch.Tensor:
    batch, _, frames, height, width = latents.shape
    painted = timestep.view(batch, 1, frames, height // 2, width // 2)
    painted = painted.repeat_interleave(2, dim=3).repeat_interleave(2, dim=4)
    return 0.5 * latents + 0.001 * painted + text.mean(dim=(1, 2)).view(batch, 1, 1, 1, 1)


def frame_timesteps(history_t: float, t: float) -> torch.Tensor:
    """[1, tokens] as the test spells it out: history frames at `history_t`, the rest at `t`, 2x3 tokens each."""
    per_frame = [history_t] * HISTORY + [t] * (FRAMES - HISTORY)
    return torch.tensor([[value for value in per_frame for _ in range(6)]])


def make_cond(*seeds: int) -> Conditioning:
    """Fixed embeddings and history; the history noise continues one generator per seed (as the backend's)."""
    generator = torch.Generator().manual_seed(1)

    def draw(*shape: int) -> torch.Tensor:
        return torch.randn(shape, generator=generator)

    return Conditioning(
        text=draw(1, TEXT_TOKENS, TEXT_DIM),
        empty_text=draw(1, TEXT_TOKENS, TEXT_DIM),
        image=draw(1, 3, 4),
        context=draw(1, 16, HISTORY, HEIGHT, WIDTH),
        history_noise=HistoryNoise([torch.Generator().manual_seed(s + 100) for s in seeds]),
    )


@pytest.fixture
def cond() -> Conditioning:
    return make_cond(0)


def run(
    sampler: DiffusionForcingSampler, cond: Conditioning, guidance: Guidance, steps: int = 4, seed: int = 0
) -> torch.Tensor:
    scheduler = new_scheduler()
    set_timesteps(scheduler, steps, torch.device("cpu"))
    cond = Conditioning(
        cond.text, cond.empty_text, cond.image, cond.context, HistoryNoise([torch.Generator().manual_seed(seed + 100)])
    )
    latents = initial_latents(cond.context, FRAMES, [torch.Generator().manual_seed(seed)])
    progress: list[float] = []
    out = sampler.sample(latents, cond, guidance, scheduler, progress.append)
    assert progress == [(i + 1) / steps for i in range(steps)]
    return out


@pytest.mark.parametrize(
    ("guidance", "batch", "calls"),
    [
        (Guidance(0.0, 0.0), False, [1]),
        (Guidance(0.0, 0.0), True, [1]),
        (Guidance(2.0, 0.0), False, [1, 1]),
        (Guidance(0.0, 1.5), False, [1, 1]),
        (Guidance(2.0, 1.5), False, [1, 1, 1]),
        (Guidance(2.0, 1.5), True, [3]),
    ],
)
def test_forwards_per_step(cond: Conditioning, guidance: Guidance, batch: bool, calls: list[int]) -> None:
    standin = StandIn()
    run(DiffusionForcingSampler(standin, batch_passes=batch), cond, guidance, steps=4)
    assert standin.calls == calls * 4


@pytest.mark.parametrize("batch", [False, True])
def test_combined_prediction_is_the_formula(cond: Conditioning, batch: bool) -> None:
    w_text, w_hist, t, clean_t, noise_t = 2.5, 1.75, torch.tensor(500), torch.tensor(71), torch.tensor(999)
    latents = torch.randn(1, 16, FRAMES, HEIGHT, WIDTH)
    latents[:, :, :HISTORY] = cond.context
    sampler = DiffusionForcingSampler(StandIn(), batch_passes=batch)
    history_noise = cond.history_noise.draw(cond.context)
    got = sampler.predict(latents, t, clean_t, noise_t, cond, Guidance(w_text, w_hist), history_noise)

    noised = latents.clone()
    noised[:, :, :HISTORY] = history_noise
    clean_steps, noised_steps = frame_timesteps(71.0, 500.0), frame_timesteps(999.0, 500.0)
    cond_out = known_output(latents, clean_steps, cond.text)
    uncond_text = known_output(latents, clean_steps, cond.empty_text)
    uncond_hist = known_output(noised, noised_steps, cond.text)
    expected = (1 + w_text + w_hist) * cond_out - w_text * uncond_text - w_hist * uncond_hist
    torch.testing.assert_close(got, expected, rtol=0, atol=1e-5)
    assert not torch.allclose(cond_out, uncond_hist) and not torch.allclose(cond_out, uncond_text)


def test_history_latents_come_out_bit_equal_to_the_context(cond: Conditioning) -> None:
    out = run(DiffusionForcingSampler(StandIn(), batch_passes=False), cond, Guidance(2.0, 1.5))
    assert torch.equal(out[:, :, :HISTORY], cond.context)
    start = initial_latents(cond.context, FRAMES, [torch.Generator().manual_seed(0)])
    assert not torch.equal(out[:, :, HISTORY:], start[:, :, HISTORY:])


def test_batched_and_sequential_passes_agree(cond: Conditioning) -> None:
    sequential = run(DiffusionForcingSampler(StandIn(), batch_passes=False), cond, Guidance(2.0, 1.5))
    batched = run(DiffusionForcingSampler(StandIn(), batch_passes=True), cond, Guidance(2.0, 1.5))
    torch.testing.assert_close(batched, sequential, rtol=0, atol=1e-6)


def test_same_seed_same_latents_other_seed_different(cond: Conditioning) -> None:
    sampler = DiffusionForcingSampler(StandIn(), batch_passes=False)
    first, again = run(sampler, cond, Guidance(2.0, 1.5), seed=7), run(sampler, cond, Guidance(2.0, 1.5), seed=7)
    other = run(sampler, cond, Guidance(2.0, 1.5), seed=8)
    assert torch.equal(first, again) and not torch.allclose(first, other)


def reference_schedule(steps: int) -> tuple[list[int], np.ndarray]:
    """The reference scheduler's (timesteps, sigmas incl. the final 0), from its formula: training sigmas
    1 - linspace(1, 1/1000, 1000)[::-1] shifted once; set_timesteps spaces linspace(max, min, N + 1)[:-1] and
    shifts again; timesteps are sigmas * 1000 cast to int64."""

    def shift(s: np.ndarray) -> np.ndarray:
        return 3.0 * s / (1.0 + 2.0 * s)

    train = shift(1.0 - np.linspace(1.0, 1.0 / 1000, 1000)[::-1])
    sigmas = shift(np.linspace(train.max(), train.min(), steps + 1)[:-1])
    return (sigmas * 1000).astype(np.int64).tolist(), np.append(sigmas, 0.0).astype(np.float32)


@pytest.mark.parametrize("steps", [40, 10])
def test_schedule_is_the_references_exactly(steps: int) -> None:
    scheduler = new_scheduler()
    timesteps = set_timesteps(scheduler, steps, torch.device("cpu")).tolist()
    expected_timesteps, expected_sigmas = reference_schedule(steps)
    assert timesteps == expected_timesteps
    np.testing.assert_array_equal(scheduler.sigmas.numpy(), expected_sigmas)
    assert abs(SIGMA_MAX - 0.999667) < 1e-6


def test_schedule_known_values() -> None:
    assert set_timesteps(new_scheduler(), 40, torch.device("cpu")).tolist()[:5] == [999, 991, 982, 973, 964]
    assert set_timesteps(new_scheduler(), 10, torch.device("cpu")).tolist() == [
        999,
        964,
        922,
        874,
        818,
        749,
        666,
        562,
        428,
        249,
    ]


class NoiseRecorder(StandIn):
    """Records the history the uncond_hist pass sees (timestep 999 on the history tokens) at every step."""

    def __init__(self) -> None:
        super().__init__()
        self.noised_history: list[torch.Tensor] = []

    def forward(self, hidden_states: torch.Tensor, timestep: torch.Tensor, **kwargs: object) -> tuple[torch.Tensor]:
        for element, steps in zip(hidden_states, timestep):
            if float(steps[0]) == 999.0 and float(steps[-1]) != 999.0:
                self.noised_history.append(element[:16, :HISTORY].clone())
        return super().forward(hidden_states, timestep, **kwargs)  # type: ignore[arg-type]


def test_replaced_history_noise_is_fresh_every_step_and_reproducible() -> None:
    def draws(seed: int) -> list[torch.Tensor]:
        recorder = NoiseRecorder()
        run(DiffusionForcingSampler(recorder, batch_passes=False), make_cond(0), Guidance(2.0, 1.5), steps=4, seed=seed)
        assert len(recorder.noised_history) == 3  # the first step's uncond_hist pass runs at t = 999 everywhere
        return recorder.noised_history

    first, again, other = draws(5), draws(5), draws(6)
    assert all(not torch.equal(a, b) for a, b in zip(first, first[1:]))
    assert all(torch.equal(a, b) for a, b in zip(first, again))
    assert not any(torch.equal(a, b) for a, b in zip(first, other))


def test_a_batch_of_candidates_equals_each_candidate_alone() -> None:
    """Candidates in one batch draw their noise from their own generators: each equals its own run."""
    sampler = DiffusionForcingSampler(StandIn(), batch_passes=True)
    cond = make_cond(0)
    scheduler = new_scheduler()
    set_timesteps(scheduler, 3, torch.device("cpu"))
    batch = Conditioning(
        cond.text,
        cond.empty_text,
        cond.image,
        cond.context,
        HistoryNoise([torch.Generator().manual_seed(s + 100) for s in (4, 9)]),
    )
    latents = initial_latents(cond.context, FRAMES, [torch.Generator().manual_seed(s) for s in (4, 9)])
    together = sampler.sample(latents, batch, Guidance(2.0, 1.5), scheduler, lambda _: None)
    for index, seed in enumerate((4, 9)):
        alone = run(sampler, cond, Guidance(2.0, 1.5), steps=3, seed=seed)
        torch.testing.assert_close(together[index : index + 1], alone, rtol=0, atol=1e-6)
    assert not torch.allclose(together[0], together[1])


def test_a_raising_progress_callback_stops_the_loop(cond: Conditioning) -> None:
    class Canceled(Exception):
        pass

    def cancel_after_two(fraction: float) -> None:
        if fraction >= 0.5:
            raise Canceled

    standin = StandIn()
    scheduler = new_scheduler()
    set_timesteps(scheduler, 4, torch.device("cpu"))
    latents = initial_latents(cond.context, FRAMES, [torch.Generator().manual_seed(0)])
    with pytest.raises(Canceled):
        DiffusionForcingSampler(standin, batch_passes=False).sample(
            latents, cond, Guidance(0, 0), scheduler, cancel_after_two
        )
    assert standin.calls == [1, 1]
