"""Diffusion Forcing sampling with history guidance and text guidance, on diffusers' UniPC flow scheduler.

Every latent frame has its own noise level: history frames are clean context (the schedule's smallest
timestep), future frames follow the schedule. Per step, up to three passes are combined:

    pred = (1 + w_text + w_hist) * cond - w_text * uncond_text - w_hist * uncond_hist

cond: clean history + instruction; uncond_text: clean history + empty prompt; uncond_hist: history replaced
by pure noise at the largest timestep + instruction. A pass whose weight is 0 is not run. The latents carry a
batch dimension, one element per candidate of the stage; the conditioning is shared by all of them.

As the reference (`sample_seq` in buoyancy99/large-video-planner): its schedule, per-token timesteps, history reset
every step, and fresh noise for the replaced history at every step. Unlike it, on purpose: the guidance
combination is float32 (closer to a float32 run than its bf16 combination).
"""

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from diffusers import UniPCMultistepScheduler, WanTransformer3DModel

FLOW_SHIFT = 3.0
TRAIN_TIMESTEPS = 1000
LATENT_CHANNELS = 16


def shift_sigmas(sigmas: np.ndarray) -> np.ndarray:
    """The flow shift s -> shift * s / (1 + (shift - 1) * s)."""
    return FLOW_SHIFT * sigmas / (1 + (FLOW_SHIFT - 1) * sigmas)


SIGMA_MAX = float(shift_sigmas(np.array(1.0 - 1.0 / TRAIN_TIMESTEPS)))
"""0.99967: the reference's scheduler builds its training sigmas `1 - linspace(1, 1/1000, 1000)[::-1]` and shifts
them once at construction; `set_timesteps` then spaces sigmas linearly from that largest one and shifts them again
(diffusers applies that second shift to the sigmas we pass). Upstream Wan instead starts at 0.999, shifted once."""


@dataclass(frozen=True)
class Guidance:
    text: float
    """w_text: weight of (cond - uncond_text); 0 skips the empty-prompt pass."""
    history: float
    """w_hist: weight of (cond - uncond_hist); 0 skips the noised-history pass."""


class HistoryNoise:
    """The pure noise that replaces the history in the uncond_hist pass, drawn afresh at every step as the
    reference does (`randn_like` inside its loop). One CPU generator per candidate: a candidate's draws depend on
    its seed alone, whatever the batch it runs in and on any device."""

    def __init__(self, generators: list[torch.Generator]) -> None:
        self.generators = generators

    def draw(self, context: torch.Tensor) -> torch.Tensor:
        """[candidates, 16, n_history, h, w] float32 on the device of `context` ([1, 16, n_history, h, w])."""
        shape = (1, *context.shape[1:])
        return torch.cat([torch.randn(shape, generator=g) for g in self.generators]).to(context.device)


@dataclass(frozen=True)
class Conditioning:
    """What the passes of one stage read; tensors on the transformer's device, batch 1 (shared by candidates)."""

    text: torch.Tensor
    """Instruction embedding, [1, 512, text_dim]."""
    empty_text: torch.Tensor
    """Empty-prompt embedding, [1, 512, text_dim]."""
    image: torch.Tensor
    """CLIP features of the stage's first frame, [1, image_tokens, image_dim]."""
    context: torch.Tensor
    """Clean history latents, [1, 16, n_history, h, w], float32."""
    history_noise: HistoryNoise
    """Draws the noise of the uncond_hist pass, per step and candidate."""

    @property
    def history_frames(self) -> int:
        return self.context.shape[2]


def new_scheduler() -> UniPCMultistepScheduler:
    """A fresh scheduler: it keeps state across steps, so every stage gets its own."""
    return UniPCMultistepScheduler(
        prediction_type="flow_prediction",
        use_flow_sigmas=True,
        flow_shift=FLOW_SHIFT,
        num_train_timesteps=TRAIN_TIMESTEPS,
    )


def set_timesteps(scheduler: UniPCMultistepScheduler, steps: int, device: torch.device) -> torch.Tensor:
    """The reference's `steps` timesteps, largest first, on `device`: sigmas linspace(SIGMA_MAX, 0, steps + 1)[:-1]
    shifted by diffusers, timesteps = sigmas * 1000 truncated to int64, final sigma 0."""
    scheduler.set_timesteps(sigmas=np.linspace(SIGMA_MAX, 0.0, steps + 1)[:-1], device=device)
    return scheduler.timesteps


def initial_latents(context: torch.Tensor, latent_frames: int, generators: list[torch.Generator]) -> torch.Tensor:
    """[candidates, 16, latent_frames, h, w] float32 on the device of `context`: each candidate's noise drawn from
    its own CPU generator (so a seed gives the same video on any device and in any batch), history replaced by
    `context`."""
    _, channels, history, height, width = context.shape
    noise = torch.cat([torch.randn((1, channels, latent_frames, height, width), generator=g) for g in generators])
    latents = noise.to(context.device)
    latents[:, :, :history] = context
    return latents


class DiffusionForcingSampler:
    """The guidance loop around a `WanTransformer3DModel` (or anything with its forward signature, `config` and
    `dtype`: the compute dtype, which diffusers reports without the modules it keeps in float32)."""

    def __init__(self, transformer: WanTransformer3DModel, batch_passes: bool) -> None:
        self.transformer = transformer
        self.batch_passes = batch_passes
        """Run the active passes as one forward of 1-3 times the candidates (faster, ~3x activation memory)."""

    def token_timesteps(
        self, latents: torch.Tensor, t: torch.Tensor, history: int, history_t: torch.Tensor
    ) -> torch.Tensor:
        """[batch, tokens] timestep per token: `history_t` for the first `history` latent frames, `t` after."""
        _, p_h, p_w = self.transformer.config.patch_size
        batch, _, frames, height, width = latents.shape
        per_frame = torch.full((frames,), float(t), device=latents.device)
        per_frame[:history] = float(history_t)
        return per_frame.repeat_interleave((height // p_h) * (width // p_w))[None].expand(batch, -1)

    def _forward(
        self, latents: torch.Tensor, timesteps: torch.Tensor, text: torch.Tensor, image: torch.Tensor
    ) -> torch.Tensor:
        """Flow prediction (eps - z0), float32, [B, 16, F, h, w]; `text` has batch B, `image` batch 1. The I2V
        mask and image channels are zeros: LVP conditions through the clean history frames instead."""
        config, dtype = self.transformer.config, self.transformer.dtype
        batch, _, frames, height, width = latents.shape
        zeros = latents.new_zeros((batch, config.in_channels - LATENT_CHANNELS, frames, height, width))
        hidden = torch.cat([latents, zeros], dim=1).to(dtype)
        output = self.transformer(
            hidden_states=hidden,
            timestep=timesteps,
            encoder_hidden_states=text.to(dtype),
            encoder_hidden_states_image=image.to(dtype).expand(batch, -1, -1),
            return_dict=False,
        )[0]
        return output.float()

    @torch.no_grad()
    def predict(
        self,
        latents: torch.Tensor,
        t: torch.Tensor,
        clean_t: torch.Tensor,
        noise_t: torch.Tensor,
        cond: Conditioning,
        guidance: Guidance,
        history_noise: torch.Tensor | None,
    ) -> torch.Tensor:
        """The combined prediction for `latents` ([B, 16, F, h, w], history already clean) at timestep `t`.
        `clean_t`/`noise_t`: the timesteps of clean and of fully noised history; `history_noise` ([B, 16,
        n_history, h, w]) replaces the history in the uncond_hist pass (needed when `guidance.history`)."""
        history, batch = cond.history_frames, latents.shape[0]
        clean_steps = self.token_timesteps(latents, t, history, clean_t)
        text = cond.text.expand(batch, -1, -1)
        passes: list[tuple[float, torch.Tensor, torch.Tensor, torch.Tensor]] = [(1.0, latents, clean_steps, text)]
        if guidance.text:
            passes.append((guidance.text, latents, clean_steps, cond.empty_text.expand(batch, -1, -1)))
        if guidance.history:
            assert history_noise is not None, "the uncond_hist pass needs history noise"
            noised = latents.clone()
            noised[:, :, :history] = history_noise
            passes.append((guidance.history, noised, self.token_timesteps(latents, t, history, noise_t), text))
        if self.batch_passes and len(passes) > 1:
            x = torch.cat([entry[1] for entry in passes])
            steps = torch.cat([entry[2] for entry in passes])
            text_ = torch.cat([entry[3] for entry in passes])
            outputs = list(self._forward(x, steps, text_, cond.image).chunk(len(passes)))
        else:
            outputs = [self._forward(x, steps, text_, cond.image) for _, x, steps, text_ in passes]
        weights = [weight for weight, *_ in passes[1:]]
        prediction = (1.0 + sum(weights)) * outputs[0]
        for weight, output in zip(weights, outputs[1:]):
            prediction = prediction - weight * output
        return prediction

    def sample(
        self,
        latents: torch.Tensor,
        cond: Conditioning,
        guidance: Guidance,
        scheduler: UniPCMultistepScheduler,
        on_progress: Callable[[float], None],
    ) -> torch.Tensor:
        """Denoise `latents` ([B, 16, F, h, w], float32) over the scheduler's timesteps; the history latents are
        reset to `cond.context` after every step, so they come out bit-equal to it. `on_progress(fraction)` runs
        after each step and may raise to cancel."""
        timesteps = scheduler.timesteps
        history = cond.history_frames
        for index, t in enumerate(timesteps):
            noise = cond.history_noise.draw(cond.context) if guidance.history else None
            prediction = self.predict(latents, t, timesteps[-1], timesteps[0], cond, guidance, noise)
            latents = scheduler.step(prediction, t, latents, return_dict=False)[0]
            latents[:, :, :history] = cond.context
            on_progress((index + 1) / len(timesteps))
        return latents
