"""The analytic FLOP count the GPU benchmark's MFU rests on, against torch's own counter on the tiny model."""

import torch
from torch.nn.attention import SDPBackend, sdpa_kernel
from torch.utils.flop_counter import FlopCounterMode

from services.planner.backends.lvp.flops import transformer_flops
from tests.planner.lvp.tiny import IMAGE_DIM, TEXT_DIM, TinyModels

FRAMES, HEIGHT, WIDTH, IMAGE_TOKENS = 3, 4, 6, 17


def test_analytic_count_matches_torchs_flop_counter(tiny_models: TinyModels) -> None:
    transformer = tiny_models.transformer
    tokens = FRAMES * (HEIGHT // 2) * (WIDTH // 2)
    inputs = {
        "hidden_states": torch.randn(1, 36, FRAMES, HEIGHT, WIDTH),
        "timestep": torch.full((1, tokens), 500.0),
        "encoder_hidden_states": torch.randn(1, 512, TEXT_DIM),
        "encoder_hidden_states_image": torch.randn(1, IMAGE_TOKENS, IMAGE_DIM),
    }
    counter = FlopCounterMode(display=False)
    # The counter has no formula for the CPU flash-attention kernel; the math kernel is plain batched matmuls.
    with counter, torch.no_grad(), sdpa_kernel(SDPBackend.MATH):
        transformer(**inputs, return_dict=False)
    expected = transformer_flops(transformer.config, FRAMES, HEIGHT, WIDTH, image_tokens=IMAGE_TOKENS)
    assert counter.get_total_flops() == expected


def test_the_14b_stage_count() -> None:
    config = {
        "patch_size": [1, 2, 2],
        "num_attention_heads": 40,
        "attention_head_dim": 128,
        "in_channels": 36,
        "out_channels": 16,
        "text_dim": 4096,
        "freq_dim": 256,
        "ffn_dim": 13824,
        "num_layers": 40,
        "image_dim": 1280,
        "added_kv_proj_dim": 5120,
    }
    flops = transformer_flops(config, 13, 60, 104)
    assert 0.8e15 < flops < 0.9e15
