"""GPU benchmark of the lvp planner backend: the full Wan 2.1 I2V 14B config with random weights in bfloat16, one
49-frame stage at 480 x 832 (13 x 60 x 104 latents, 20,280 tokens), driven through the backend's own sampler.

Prints, for the three guidance passes (w_text 2.0, w_hist 1.5) run in turn and batched into one forward, at
`samples` 1 and 4 (best-of-N candidates as a batch dimension of the latents): seconds per denoising step and per
candidate, peak GPU memory, and model FLOP utilisation = analytic FLOPs per step (3 forwards per candidate,
counted in services/planner/backends/lvp/flops.py, checked against torch's FlopCounterMode in the tests) /
(seconds per step x the card's dense bf16 peak). Target: MFU >= 45%.

Then a 49-frame stage (40 steps) of this backend against the reference implementation's pattern at the same
settings: three sequential passes per step, and the VAE encoding all 49 frames where this backend encodes
only the history frame. The reference pattern is timed with the same modules here (upstream's own code is not
installed); stage times are per-step times x 40 plus the measured VAE encode and decode.

    python bench/bench_planner_gpu.py [--measure-steps 3] [--stage-steps 40] [--peak-tflops N] [--smoke]

Without CUDA it prints that no GPU is present and exits 0. `--smoke` runs the same code on a tiny config on
the CPU (a check of the script, not a measurement).
"""

import argparse
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from diffusers import AutoencoderKLWan, WanTransformer3DModel

from services.planner.backends.lvp.flops import transformer_flops
from services.planner.backends.lvp.loader import CONFIG_DIR, fp32_rule
from services.planner.backends.lvp.sampler import (
    Conditioning,
    DiffusionForcingSampler,
    Guidance,
    HistoryNoise,
    initial_latents,
    new_scheduler,
    set_timesteps,
)

# Dense (no sparsity) bf16 tensor-core peaks from the vendor data sheets, TFLOP/s, by device-name fragment.
PEAK_TFLOPS = {
    "H100 PCIe": 756.0,
    "H100 NVL": 835.0,
    "H100": 989.4,
    "H200": 989.4,
    "GH200": 989.4,
    "A100": 312.0,
    "L40S": 362.1,
    "B200": 2250.0,
}
GUIDANCE = Guidance(text=2.0, history=1.5)
PASSES = 3
MODES = (
    ("3 passes in turn", False, 1),
    ("3 passes batched", True, 1),
    ("samples 4, in turn", False, 4),
    ("samples 4, batched", True, 4),
)
"""(label, guidance passes batched, candidates per forward)."""
SMOKE_TRANSFORMER = {
    "patch_size": [1, 2, 2],
    "num_attention_heads": 2,
    "attention_head_dim": 8,
    "in_channels": 36,
    "out_channels": 16,
    "text_dim": 32,
    "freq_dim": 16,
    "ffn_dim": 32,
    "num_layers": 2,
    "image_dim": 24,
    "added_kv_proj_dim": 16,
    "cross_attn_norm": True,
    "qk_norm": "rms_norm_across_heads",
    "eps": 1e-6,
}
SMOKE_VAE = {
    "base_dim": 4,
    "z_dim": 16,
    "dim_mult": [1, 2, 4, 4],
    "num_res_blocks": 2,
    "temperal_downsample": [False, True, True],
}


@dataclass(frozen=True)
class Setup:
    """What one run measures: sizes, device and dtype."""

    transformer_config: dict
    vae_config: dict
    frames: int
    height: int
    width: int
    device: torch.device
    dtype: torch.dtype


def peak_flops(device: torch.device, override_tflops: float | None) -> float | None:
    """The card's dense bf16 peak, FLOP/s; None when unknown (pass --peak-tflops)."""
    if override_tflops:
        return override_tflops * 1e12
    name = torch.cuda.get_device_name(device)
    return next((tflops * 1e12 for fragment, tflops in PEAK_TFLOPS.items() if fragment in name), None)


def synchronize(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def timed(device: torch.device, run: Callable[[], object]) -> float:
    """Wall seconds of `run()`, GPU work included."""
    synchronize(device)
    start = time.perf_counter()
    run()
    synchronize(device)
    return time.perf_counter() - start


def build_transformer(setup: Setup) -> WanTransformer3DModel:
    """Random weights created directly in `setup.dtype` on the device (30.5 GiB for 14B in bf16), with the
    modules diffusers keeps in float32 in float32, as the loader places them."""
    default = torch.get_default_dtype()
    torch.set_default_dtype(setup.dtype)
    try:
        with torch.device(setup.device):
            model = WanTransformer3DModel.from_config(setup.transformer_config)
    finally:
        torch.set_default_dtype(default)
    dtype_for = fp32_rule(model, setup.dtype)
    for name, parameter in model.named_parameters():
        parameter.data = parameter.data.to(dtype_for(name))
    return model.eval().requires_grad_(False)


def conditioning(setup: Setup, latent_height: int, latent_width: int, candidates: int) -> Conditioning:
    """Random embeddings of the real sizes and a one-frame clean history, as stage 1 has; `candidates` history
    noise generators."""
    config = setup.transformer_config
    height, width = latent_height, latent_width

    def draw(*shape: int, dtype: torch.dtype = setup.dtype) -> torch.Tensor:
        return torch.randn(shape, device=setup.device, dtype=dtype)

    return Conditioning(
        text=draw(1, 512, config["text_dim"]),
        empty_text=draw(1, 512, config["text_dim"]),
        image=draw(1, 257, config["image_dim"]),
        context=draw(1, 16, 1, height, width, dtype=torch.float32),
        history_noise=HistoryNoise([torch.Generator().manual_seed(i) for i in range(candidates)]),
    )


def seconds_per_step(
    sampler: DiffusionForcingSampler, cond: Conditioning, latent_frames: int, steps: int, device: torch.device
) -> float:
    """One warm-up step, then the mean over `steps` steps of the real loop (passes + scheduler step), for as many
    candidates as `cond` has history-noise generators."""

    def run(count: int) -> None:
        scheduler = new_scheduler()
        set_timesteps(scheduler, count, device)
        generators = [torch.Generator().manual_seed(i) for i in range(len(cond.history_noise.generators))]
        latents = initial_latents(cond.context, latent_frames, generators)
        sampler.sample(latents, cond, GUIDANCE, scheduler, lambda _: None)

    run(1)
    return timed(device, lambda: run(steps)) / steps


def measure_mode(
    model: WanTransformer3DModel,
    cond: Conditioning,
    latent_frames: int,
    batched: bool,
    steps: int,
    device: torch.device,
) -> tuple[float, float | None] | None:
    """(seconds per step, peak GPU memory GiB or None on the CPU), or None when it does not fit in memory."""
    if device.type == "cuda":
        torch.cuda.empty_cache()
        torch.cuda.reset_peak_memory_stats(device)
    try:
        seconds = seconds_per_step(
            DiffusionForcingSampler(model, batch_passes=batched), cond, latent_frames, steps, device
        )
    except torch.OutOfMemoryError:
        return None
    peak = torch.cuda.max_memory_allocated(device) / 2**30 if device.type == "cuda" else None
    return seconds, peak


def vae_seconds(setup: Setup) -> tuple[float, float, float]:
    """(encode 1 frame, encode all frames, decode all latents), seconds, float32 VAE with random weights."""
    with torch.device(setup.device):
        vae = AutoencoderKLWan.from_config(setup.vae_config).eval().requires_grad_(False)
    video = torch.rand(1, 3, setup.frames, setup.height, setup.width, device=setup.device) * 2 - 1
    latents = torch.randn(1, 16, 1 + (setup.frames - 1) // 4, setup.height // 8, setup.width // 8, device=setup.device)
    with torch.no_grad():
        vae.encode(video[:, :, :1])  # warm-up
        one = timed(setup.device, lambda: vae.encode(video[:, :, :1]))
        every = timed(setup.device, lambda: vae.encode(video))
        decode = timed(setup.device, lambda: vae.decode(latents))
    return one, every, decode


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--measure-steps", type=int, default=3, help="denoising steps timed per mode")
    parser.add_argument("--stage-steps", type=int, default=40, help="steps of the stage the times are scaled to")
    parser.add_argument("--peak-tflops", type=float, default=None, help="the card's dense bf16 peak, TFLOP/s")
    parser.add_argument("--smoke", action="store_true", help="tiny config on the CPU: checks the script only")
    args = parser.parse_args(argv)
    if args.smoke:
        setup = Setup(SMOKE_TRANSFORMER, SMOKE_VAE, 49, 32, 32, torch.device("cpu"), torch.float32)
    elif not torch.cuda.is_available():
        print("bench_planner_gpu: no GPU present (torch.cuda.is_available() is False); nothing measured.")
        return 0
    else:
        setup = Setup(
            WanTransformer3DModel.load_config(CONFIG_DIR / "transformer"),
            AutoencoderKLWan.load_config(CONFIG_DIR / "vae"),
            49,
            480,
            832,
            torch.device("cuda"),
            torch.bfloat16,
        )
    latent_size = (1 + (setup.frames - 1) // 4, setup.height // 8, setup.width // 8)
    flops_per_step = PASSES * transformer_flops(setup.transformer_config, *latent_size)
    peak = None if args.smoke else peak_flops(setup.device, args.peak_tflops)
    device_name = "CPU (smoke)" if args.smoke else torch.cuda.get_device_name(setup.device)
    print(
        f"device: {device_name}; {setup.frames} frames x {setup.height} x {setup.width}, latents {latent_size}, "
        f"{setup.dtype}; analytic {flops_per_step / 1e12:.1f} TFLOP per step ({PASSES} forwards)"
    )

    model = build_transformer(setup)
    parameters = sum(parameter.numel() for parameter in model.parameters())
    print(f"transformer: {parameters:,} parameters")
    results: dict[str, float] = {}
    for label, batched, candidates in MODES:
        cond = conditioning(setup, *latent_size[1:], candidates)
        measured = measure_mode(model, cond, latent_size[0], batched, args.measure_steps, setup.device)
        if measured is None:
            print(f"{label:18s}: out of memory")
            continue
        seconds, memory = measured
        if candidates == 1:
            results[label] = seconds
        flops = candidates * flops_per_step
        utilisation = f"{100 * flops / (seconds * peak):.1f}%" if peak else "n/a (unknown peak)"
        memory_text = f"{memory:.1f} GiB" if memory is not None else "n/a"
        print(
            f"{label:18s}: {seconds:.3f} s/step, {seconds / candidates:.3f} s/step per candidate, "
            f"peak memory {memory_text}, MFU {utilisation} (target >= 45%)"
        )
    del model
    if not results:
        return 1

    encode_one, encode_all, decode = vae_seconds(setup)
    best = min(results.values())
    ours = args.stage_steps * best + encode_one + decode
    reference = args.stage_steps * results.get("3 passes in turn", best) + encode_all + decode
    print(
        f"VAE: encode 1 frame {encode_one:.2f} s, encode {setup.frames} frames {encode_all:.2f} s, "
        f"decode {decode:.2f} s"
    )
    print(
        f"{args.stage_steps}-step stage: this backend {ours:.1f} s (best mode, history-only encode); "
        f"reference pattern {reference:.1f} s (3 sequential passes, full encode); speed-up {reference / ours:.2f}x"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
