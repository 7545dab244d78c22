"""Analytic FLOP count of one WanTransformer3DModel forward, for model FLOP utilisation (MFU).

Counted: every matrix multiply (2 FLOPs per multiply-add) and attention's two batched products; not counted:
norms, modulation, RoPE, softmax, activations (elementwise, < 1% here, the usual MFU convention). With
L = video tokens, C = 512 text + 257 image tokens, d = heads x head_dim, f = ffn_dim, per block:

    self-attention   q, k, v, o projections 4 * 2 L d^2  +  scores and weighted sum 2 * 2 L^2 d
    cross-attention  q, o projections 2 * 2 L d^2  +  text k, v 2 * 2 * 512 d^2  +  image k, v 2 * 2 * 257 d^2
                     +  scores and weighted sums 2 * 2 L C d
    feed-forward     2 * 2 L d f

and once per forward: the patch embedding (2 L * in_channels * patch volume * d), the text embedder, the image
embedder, the per-token time embedder and 6-way time projection (LVP's per-token timesteps run them on all L
tokens: 2 L (freq_dim d + d^2 + 6 d^2)), and the output projection. At 49 frames x 480 x 832 (L = 20,280) the
14B model does ~0.85 PFLOP per forward, 95% of it in the blocks. The test suite checks the count against
torch's FlopCounterMode on a tiny model.
"""

from collections.abc import Mapping
from math import prod
from typing import Any


def transformer_flops(
    config: Mapping[str, Any],
    latent_frames: int,
    latent_height: int,
    latent_width: int,
    text_tokens: int = 512,
    image_tokens: int = 257,
) -> int:
    """FLOPs of one forward at batch size 1 with per-token timesteps; latent size in latent pixels."""
    p_t, p_h, p_w = config["patch_size"]
    tokens = (latent_frames // p_t) * (latent_height // p_h) * (latent_width // p_w)
    d = config["num_attention_heads"] * config["attention_head_dim"]
    context = text_tokens + image_tokens
    image_dim = config["image_dim"]
    self_attention = 4 * 2 * tokens * d * d + 2 * 2 * tokens * tokens * d
    cross_attention = (
        2 * 2 * tokens * d * d
        + 2 * 2 * text_tokens * d * d
        + 2 * 2 * image_tokens * config["added_kv_proj_dim"] * d
        + 2 * 2 * tokens * context * d
    )
    feed_forward = 2 * 2 * tokens * d * config["ffn_dim"]
    blocks = config["num_layers"] * (self_attention + cross_attention + feed_forward)
    patch_embedding = 2 * tokens * config["in_channels"] * prod(config["patch_size"]) * d
    text_embedder = 2 * text_tokens * (config["text_dim"] * d + d * d)
    image_embedder = 2 * image_tokens * (image_dim * image_dim + image_dim * d)
    time = 2 * tokens * (config["freq_dim"] * d + d * d + 6 * d * d)
    output = 2 * tokens * d * config["out_channels"] * prod(config["patch_size"])
    return blocks + patch_embedding + text_embedder + image_embedder + time + output
