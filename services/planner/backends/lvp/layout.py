"""Where the model files live in `LVP_MODEL_DIR`: the original release layout or the diffusers layout."""

from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path

from services.planner.backends.lvp.errors import ModelFilesError

CHECKPOINT = "lvp_14B.ckpt"
VAE_FILE = "Wan2.1_VAE.pth"
TRANSFORMER_DIR, VAE_DIR = "transformer", "vae"
TEXT_ENCODER_DIR, TOKENIZER_DIR, IMAGE_ENCODER_DIR = "text_encoder", "tokenizer", "image_encoder"
WAN_ENCODER_FILES = ("models_t5_umt5-xxl-enc-bf16.pth", "models_clip_open-clip-xlm-roberta-large-vit-huge-14.pth")

EXPECTED_LAYOUTS = f"""Expected one of two layouts in LVP_MODEL_DIR:
  original (as released):
    {CHECKPOINT}                 Lightning checkpoint; DiT weights under `model.` in original Wan naming
    {VAE_FILE}               Wan 2.1 VAE state dict, original Wan naming
    {TEXT_ENCODER_DIR}/*.safetensors   UMT5-XXL encoder, transformers UMT5EncoderModel naming
    {TOKENIZER_DIR}/                 google/umt5-xxl tokenizer files (tokenizer.json or spiece.model,
                                     tokenizer_config.json)
    {IMAGE_ENCODER_DIR}/*.safetensors  CLIP ViT-H/14 vision tower, transformers CLIPVisionModelWithProjection naming
  diffusers (written by `lvp convert`):
    {TRANSFORMER_DIR}/*.safetensors    WanTransformer3DModel, diffusers naming (shards + index)
    {VAE_DIR}/*.safetensors            AutoencoderKLWan, diffusers naming
    {TEXT_ENCODER_DIR}/, {TOKENIZER_DIR}/, {IMAGE_ENCODER_DIR}/   as above
The encoder folders are those of the Wan-AI/Wan2.1-I2V-14B-480P-Diffusers release: Wan's own
{WAN_ENCODER_FILES[0]} and {WAN_ENCODER_FILES[1]} use Wan's private naming, which no
library converts, so they are not read. Architectures come from the config.json files shipped in the repo."""


class Layout(StrEnum):
    ORIGINAL = "original"
    DIFFUSERS = "diffusers"


@dataclass(frozen=True)
class ModelFiles:
    """Paths of every part of the model, checked to exist."""

    layout: Layout
    transformer: Path
    """`lvp_14B.ckpt` (original) or the `transformer/` folder of safetensors shards (diffusers)."""
    vae: Path
    """`Wan2.1_VAE.pth` (original) or the `vae/` folder (diffusers)."""
    text_encoder: Path
    tokenizer: Path
    image_encoder: Path


def _missing_shards(folder: Path) -> str | None:
    if not folder.is_dir():
        return f"{folder}: folder not found"
    if not any(folder.glob("*.safetensors")):
        return f"{folder}: no *.safetensors file"
    return None


def locate(model_dir: Path | None) -> ModelFiles:
    """Find the model's files in `model_dir`; raise one ModelFilesError naming every missing file."""
    if model_dir is None or not model_dir.is_dir():
        raise ModelFilesError(model_dir, ["LVP_MODEL_DIR is not set or is not a folder"], EXPECTED_LAYOUTS)
    layout = Layout.DIFFUSERS if (model_dir / TRANSFORMER_DIR).is_dir() else Layout.ORIGINAL
    if layout is Layout.DIFFUSERS:
        transformer, vae = model_dir / TRANSFORMER_DIR, model_dir / VAE_DIR
        problems = [_missing_shards(transformer), _missing_shards(vae)]
    else:
        transformer, vae = model_dir / CHECKPOINT, model_dir / VAE_FILE
        problems = [None if path.is_file() else f"{path}: file not found" for path in (transformer, vae)]
    text_encoder, image_encoder = model_dir / TEXT_ENCODER_DIR, model_dir / IMAGE_ENCODER_DIR
    tokenizer = model_dir / TOKENIZER_DIR
    problems += [_missing_shards(text_encoder), _missing_shards(image_encoder)]
    if not tokenizer.is_dir():
        problems.append(f"{tokenizer}: folder not found")
    found = [problem for problem in problems if problem]
    if found and any((model_dir / name).exists() for name in WAN_ENCODER_FILES):
        found.append("found Wan's own encoder .pth files: they are not read (see below)")
    if found:
        raise ModelFilesError(model_dir, found, EXPECTED_LAYOUTS)
    return ModelFiles(layout, transformer, vae, text_encoder, tokenizer, image_encoder)
