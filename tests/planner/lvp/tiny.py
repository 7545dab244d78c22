"""Tiny random-weight models of the real classes, saved in the original LVP layout (Lightning checkpoint with
`model.`-prefixed Wan names, Wan VAE file, transformers encoder folders, a tokenizer built offline)."""

from dataclasses import dataclass
from pathlib import Path

import torch
from diffusers import AutoencoderKLWan, WanTransformer3DModel
from diffusers.loaders.single_file_utils import convert_wan_transformer_to_diffusers, convert_wan_vae_to_diffusers
from tokenizers import Tokenizer, models, pre_tokenizers, processors
from transformers import (
    CLIPVisionConfig,
    CLIPVisionModelWithProjection,
    PreTrainedTokenizerFast,
    UMT5Config,
    UMT5EncoderModel,
)

from tests.planner.lvp.wan_original import to_original

TEXT_DIM, IMAGE_DIM, INNER_DIM = 32, 24, 16
TRANSFORMER = {
    "patch_size": [1, 2, 2],
    "num_attention_heads": 2,
    "attention_head_dim": 8,
    "in_channels": 36,
    "out_channels": 16,
    "text_dim": TEXT_DIM,
    "freq_dim": 16,
    "ffn_dim": 32,
    "num_layers": 2,
    "cross_attn_norm": True,
    "qk_norm": "rms_norm_across_heads",
    "eps": 1e-6,
    "image_dim": IMAGE_DIM,
    "added_kv_proj_dim": INNER_DIM,
    "rope_max_seq_len": 64,
}
# Same block structure as Wan 2.1's VAE (four levels, two residual blocks each: diffusers' converter relies on
# it), 4 base channels instead of 96.
VAE = {
    "base_dim": 4,
    "z_dim": 16,
    "dim_mult": [1, 2, 4, 4],
    "num_res_blocks": 2,
    "temperal_downsample": [False, True, True],
}
WORDS = [
    "<pad>",
    "</s>",
    "<unk>",
    "a",
    "hand",
    "picks",
    "up",
    "the",
    "cup",
    "moves",
    "it",
    "left",
    "right",
    "opens",
    "drawer",
    "and",
    "red",
    "blue",
]


def text_config() -> UMT5Config:
    return UMT5Config(
        vocab_size=len(WORDS),
        d_model=TEXT_DIM,
        d_kv=8,
        d_ff=48,
        num_layers=2,
        num_heads=4,
        relative_attention_num_buckets=8,
        relative_attention_max_distance=16,
        feed_forward_proj="gated-gelu",
        pad_token_id=0,
        eos_token_id=1,
        decoder_start_token_id=0,
    )


def image_config() -> CLIPVisionConfig:
    return CLIPVisionConfig(
        hidden_size=IMAGE_DIM,
        intermediate_size=48,
        num_attention_heads=2,
        num_hidden_layers=3,
        patch_size=8,
        image_size=32,
        projection_dim=16,
    )


def write_configs(config_dir: Path, transformer: dict = TRANSFORMER, vae: dict = VAE) -> Path:
    """Tiny config.json files in the layout of the shipped `config/` folder."""
    with torch.device("meta"):
        WanTransformer3DModel(**transformer).save_config(config_dir / "transformer")
        AutoencoderKLWan(**vae).save_config(config_dir / "vae")
    text_config().save_pretrained(config_dir / "text_encoder")
    image_config().save_pretrained(config_dir / "image_encoder")
    return config_dir


def save_tokenizer(folder: Path) -> None:
    """A word-level tokenizer that, like UMT5's, pads with id 0 and ends every text with `</s>` (id 1)."""
    tokenizer = Tokenizer(models.WordLevel({word: i for i, word in enumerate(WORDS)}, unk_token="<unk>"))
    tokenizer.pre_tokenizer = pre_tokenizers.Whitespace()
    tokenizer.post_processor = processors.TemplateProcessing(single="$A </s>", special_tokens=[("</s>", 1)])
    PreTrainedTokenizerFast(
        tokenizer_object=tokenizer, pad_token="<pad>", eos_token="</s>", unk_token="<unk>"
    ).save_pretrained(folder)


@dataclass
class TinyModels:
    """Random-weight modules whose state dicts are the ground truth of the loader tests."""

    transformer: WanTransformer3DModel
    vae: AutoencoderKLWan
    text_encoder: UMT5EncoderModel
    image_encoder: CLIPVisionModelWithProjection

    def state_dicts(self) -> dict[str, dict[str, torch.Tensor]]:
        return {
            part: getattr(self, part).state_dict() for part in ("transformer", "vae", "text_encoder", "image_encoder")
        }


def build_models(seed: int = 0, transformer: dict = TRANSFORMER, vae: dict = VAE) -> TinyModels:
    """Random-weight modules; `transformer` and `vae` are the kwargs of their classes (the configs above by
    default)."""
    torch.manual_seed(seed)
    models = TinyModels(
        WanTransformer3DModel(**transformer),
        AutoencoderKLWan(**vae),
        UMT5EncoderModel(text_config()),
        CLIPVisionModelWithProjection(image_config()),
    )
    # Some parameters start at exactly 0 or 1; randomise every tensor so that a swapped name shows.
    with torch.no_grad():
        for module in (models.transformer, models.vae, models.text_encoder, models.image_encoder):
            for parameter in module.parameters():
                parameter.normal_(0.0, 0.2)
    return models


def assert_same_tensors(expected: dict[str, torch.Tensor], got: dict[str, torch.Tensor]) -> None:
    """Same names, bit-equal values."""
    assert got.keys() == expected.keys()
    assert [name for name in expected if not torch.equal(expected[name], got[name])] == []


def save_original_layout(models: TinyModels, model_dir: Path) -> Path:
    """`model_dir` as the LVP release lays it out: the DiT in a Lightning checkpoint (with the other keys a
    Lightning module saves next to it), the VAE in Wan's naming, encoders as transformers folders."""
    model_dir.mkdir(parents=True, exist_ok=True)
    dit = to_original(convert_wan_transformer_to_diffusers, models.transformer.state_dict())
    state = {f"model.{name}": tensor for name, tensor in dit.items()}
    state["vae.encoder.conv1.weight"] = torch.zeros(1)  # a Lightning module's other submodules: not the DiT
    torch.save(
        {"state_dict": state, "epoch": 3, "global_step": 1200, "pytorch-lightning_version": "2.4.0"},
        model_dir / "lvp_14B.ckpt",
    )
    torch.save(to_original(convert_wan_vae_to_diffusers, models.vae.state_dict()), model_dir / "Wan2.1_VAE.pth")
    models.text_encoder.save_pretrained(model_dir / "text_encoder")
    models.image_encoder.save_pretrained(model_dir / "image_encoder")
    save_tokenizer(model_dir / "tokenizer")
    return model_dir
