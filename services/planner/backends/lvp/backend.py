"""The `lvp` planner backend: one stage of video from an image (or the previous stage's last frames) and an
instruction, with the LVP model loaded once per worker."""

from pathlib import Path
from typing import Literal

import numpy as np
import torch

from services.planner.backends.base import (
    FRAMES_PER_STAGE,
    HEIGHT,
    WIDTH,
    PlannerBackend,
    ProgressCallback,
    StageInput,
    StageOutput,
    unit_frames,
)
from services.planner.backends.lvp.image import ImageEncoder
from services.planner.backends.lvp.loader import CONFIG_DIR, LvpModels, load_models
from services.planner.backends.lvp.sampler import (
    Conditioning,
    DiffusionForcingSampler,
    Guidance,
    HistoryNoise,
    initial_latents,
    new_scheduler,
    set_timesteps,
)
from services.planner.backends.lvp.text import TextEncoder
from shared.errors import InvalidInput
from shared.settings import Settings

HISTORY_FRAMES = (1, 5, 9, 13, 17, 21)
"""Pixel frames a stage may continue from: (n - 1) % 4 == 0 (the VAE's 4x temporal stride), at most 21."""
DTYPES = {"bfloat16": torch.bfloat16, "float16": torch.float16, "float32": torch.float32}
DeviceName = Literal["auto", "cuda", "cpu"] | str
DtypeName = Literal["auto", "bfloat16", "float16", "float32"]


def resolve_device(name: DeviceName) -> torch.device:
    """ "auto": the first CUDA device when there is one, else the CPU."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def resolve_dtype(name: DtypeName, device: torch.device) -> torch.dtype:
    """ "auto": bfloat16 on CUDA, float32 on the CPU."""
    if name == "auto":
        return torch.bfloat16 if device.type == "cuda" else torch.float32
    return DTYPES[name]


def to_uint8(frames: np.ndarray) -> np.ndarray:
    """Float frames in [0, 1] -> uint8, rounded to the nearest level."""
    return np.round(frames * 255.0).astype(np.uint8)


class LvpBackend(PlannerBackend):
    """Wan 2.1 I2V 14B fine-tuned with Diffusion Forcing, sampled with history and text guidance.

    Stage 1 continues from the plan's image (one history frame), stage k > 1 from `inp.history`; the output's
    first h frames are the VAE reconstruction of those h history frames. The candidates of a stage are a batch
    dimension of the latents, at most `max_batch` per transformer forward."""

    name = "lvp"

    def __init__(
        self,
        models: LvpModels,
        *,
        device: torch.device,
        batch_guidance: bool = False,
        max_batch: int = 4,
        width: int = WIDTH,
        height: int = HEIGHT,
        num_frames: int = FRAMES_PER_STAGE,
    ) -> None:
        """`models` on `device` (the encoders may live on the CPU: they move to `device` only while encoding).
        `width`/`height` in pixels (multiples of 16), `num_frames` = 1 + 4k frames per stage; tests shrink them,
        production keeps 832 x 480 x 49."""
        if width % 16 or height % 16 or (num_frames - 1) % 4:
            raise ValueError(f"frame size must be multiples of 16 and frames 1 + 4k, got {width}x{height}x{num_frames}")
        if max_batch < 1:
            raise ValueError(f"max_batch must be at least 1, got {max_batch}")
        self.max_batch = max_batch
        self.models, self.device = models, device
        self.width, self.height, self.num_frames = width, height, num_frames
        self.text_encoder = TextEncoder(models.text_encoder, models.tokenizer, device)
        self.image_encoder = ImageEncoder(models.image_encoder, device)
        self.sampler = DiffusionForcingSampler(models.transformer, batch_guidance)
        self.vae_stride = models.vae.config.scale_factor_temporal

    @classmethod
    def load(
        cls,
        model_dir: Path | None,
        *,
        config_dir: Path = CONFIG_DIR,
        device: DeviceName = "auto",
        dtype: DtypeName = "auto",
        batch_guidance: bool = False,
        offload_encoders: bool = False,
        max_batch: int = 4,
        width: int = WIDTH,
        height: int = HEIGHT,
        num_frames: int = FRAMES_PER_STAGE,
    ) -> "LvpBackend":
        """Load the model from `model_dir` (see `layout.EXPECTED_LAYOUTS`) and build the backend.
        `offload_encoders` keeps UMT5 and CLIP in CPU memory between encodings (saves ~12 GB of GPU memory)."""
        target = resolve_device(device)
        encoder_device = torch.device("cpu") if offload_encoders else target
        models = load_models(
            model_dir,
            config_dir=config_dir,
            device=target,
            dtype=resolve_dtype(dtype, target),
            encoder_device=encoder_device,
        )
        return cls(
            models,
            device=target,
            batch_guidance=batch_guidance,
            max_batch=max_batch,
            width=width,
            height=height,
            num_frames=num_frames,
        )

    @classmethod
    def from_settings(cls, settings: Settings) -> "LvpBackend":
        """The backend as `LVP_MODEL_DIR` and the `LVP_PLANNER_*` settings describe it."""
        return cls.load(
            settings.model_dir,
            config_dir=settings.model_config_dir or CONFIG_DIR,
            device=settings.planner_device,
            dtype=settings.planner_dtype,
            batch_guidance=settings.planner_batch_guidance,
            offload_encoders=settings.planner_offload_encoders,
            max_batch=settings.planner_max_batch,
        )

    def generate(self, inp: StageInput, on_progress: ProgressCallback) -> StageOutput:
        return self.generate_candidates(inp, [inp.seed], on_progress)[0]

    def generate_candidates(
        self, inp: StageInput, seeds: list[int], on_progress: ProgressCallback
    ) -> list[StageOutput]:
        history = self.check_inputs(inp)  # 1. check inputs
        text, empty_text, image = self.encode_conditions(inp.instruction, history[0])  # 2. encode text, image
        context = self.encode_video(history)  # 3. encode the history
        guidance = Guidance(text=inp.text_guidance, history=inp.history_guidance)
        chunks = [seeds[i : i + self.max_batch] for i in range(0, len(seeds), self.max_batch)]
        outputs: list[StageOutput] = []
        for number, chunk in enumerate(chunks):
            scheduler = new_scheduler()  # 4. set timesteps
            set_timesteps(scheduler, inp.steps, self.device)
            latents, cond = self.prepare_latents(context, text, empty_text, image, chunk)  # 5. history + noise

            def progress(fraction: float, number: int = number) -> None:
                on_progress((number + fraction) / len(chunks))

            latents = self.sampler.sample(latents, cond, guidance, scheduler, progress)  # 6. denoise
            for index in range(len(chunk)):  # 7. decode, one at a time
                video = self.decode_unit(latents[index : index + 1])
                outputs.append(
                    StageOutput(
                        frames=to_uint8(video),
                        state={"history_frames": len(history)},
                        tail=video[len(video) - inp.keep_frames :],
                    )
                )
        return outputs

    def check_inputs(self, inp: StageInput) -> np.ndarray:
        """The frames this stage continues from, (h, H, W, 3) float32 in [0, 1]: the plan's image for stage 1,
        else `inp.history`."""
        frame = (self.height, self.width, 3)
        if inp.image.shape != frame or inp.image.dtype != np.uint8:
            raise InvalidInput(f"image must be {frame} uint8, got {inp.image.shape} {inp.image.dtype}")
        if inp.steps < 1:
            raise InvalidInput(f"steps must be at least 1, got {inp.steps}")
        if inp.text_guidance < 0 or inp.history_guidance < 0:
            raise InvalidInput(
                f"guidance weights must be >= 0, got text {inp.text_guidance}, history {inp.history_guidance}"
            )
        if not 1 <= inp.keep_frames < self.num_frames:
            raise InvalidInput(f"keep_frames must be 1..{self.num_frames - 1}, got {inp.keep_frames}")
        if inp.history is None:
            return unit_frames(inp.image[None])
        count = len(inp.history)
        if count not in HISTORY_FRAMES or count >= self.num_frames:
            raise InvalidInput(f"history_frames must be 1, 5, 9, 13, 17 or 21 and below {self.num_frames}, got {count}")
        if inp.history.shape[1:] != frame or inp.history.dtype not in (np.uint8, np.float32):
            raise InvalidInput(
                f"history frames must be {frame} float32 or uint8, got {inp.history.shape[1:]} {inp.history.dtype}"
            )
        return unit_frames(inp.history)

    def encode_conditions(
        self, instruction: str, first_frame: np.ndarray
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(instruction [1, 512, D], empty prompt [1, 512, D], CLIP features of `first_frame` [1, 257, 1280]),
        all in the transformer's dtype on its device; `first_frame` float32 in [0, 1]. Text embeddings are cached
        per text."""
        dtype = self.models.transformer.dtype  # not the first parameter's: some stay float32
        text, empty = self.text_encoder(instruction), self.text_encoder("")
        image = self.image_encoder(first_frame)
        return text.to(dtype), empty.to(dtype), image.to(dtype)

    def prepare_latents(
        self, context: torch.Tensor, text: torch.Tensor, empty_text: torch.Tensor, image: torch.Tensor, seeds: list[int]
    ) -> tuple[torch.Tensor, Conditioning]:
        """Latents [len(seeds), 16, F, h, w] with the history `context` and each candidate's noise drawn from its
        seed, and the conditioning whose history noise continues each candidate's generator."""
        latent_frames = 1 + (self.num_frames - 1) // self.vae_stride
        generators = [torch.Generator("cpu").manual_seed(seed) for seed in seeds]
        latents = initial_latents(context, latent_frames, generators)
        return latents, Conditioning(text, empty_text, image, context, HistoryNoise(generators))

    @torch.no_grad()
    def encode_video(self, frames: np.ndarray) -> torch.Tensor:
        """(T, H, W, 3) RGB, float32 in [0, 1] or uint8 -> normalised latents [1, 16, 1 + (T - 1) / 4, H / 8,
        W / 8], float32. Only the history frames are encoded: the VAE is causal, so they give exactly the first
        latents of encoding the whole clip, which the reference does."""
        vae = self.models.vae
        pixels = torch.from_numpy(unit_frames(frames)).to(self.device).permute(3, 0, 1, 2)[None] * 2.0 - 1.0
        latents = vae.encode(pixels).latent_dist.mode()
        mean, inv_std = self._latent_stats()
        return (latents - mean) * inv_std

    @torch.no_grad()
    def decode_unit(self, latents: torch.Tensor) -> np.ndarray:
        """Normalised latents [1, 16, F, h, w] -> (num_frames, H, W, 3) float32 RGB in [0, 1]."""
        mean, inv_std = self._latent_stats()
        video = self.models.vae.decode(latents / inv_std + mean, return_dict=False)[0]
        return ((video[0].clamp(-1.0, 1.0) + 1.0) / 2.0).permute(1, 2, 3, 0).float().cpu().numpy()

    def decode(self, latents: torch.Tensor) -> np.ndarray:
        """Normalised latents [1, 16, F, h, w] -> (num_frames, H, W, 3) uint8 RGB."""
        return to_uint8(self.decode_unit(latents))

    def _latent_stats(self) -> tuple[torch.Tensor, torch.Tensor]:
        config = self.models.vae.config
        shape = (1, config.z_dim, 1, 1, 1)
        mean = torch.tensor(config.latents_mean, device=self.device).view(shape)
        inv_std = 1.0 / torch.tensor(config.latents_std, device=self.device).view(shape)
        return mean, inv_std
