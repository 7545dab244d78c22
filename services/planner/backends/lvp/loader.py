"""Load the LVP model from `LVP_MODEL_DIR`: architectures from the shipped config.json files, weights from the
folder (original or diffusers layout), every tensor checked by name and shape before anything is loaded."""

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import torch
from accelerate import init_empty_weights
from diffusers import AutoencoderKLWan, WanTransformer3DModel
from diffusers.loaders.single_file_utils import convert_wan_transformer_to_diffusers, convert_wan_vae_to_diffusers
from diffusers.models.modeling_utils import ModelMixin
from transformers import AutoTokenizer, CLIPVisionModelWithProjection, PreTrainedModel, UMT5EncoderModel
from transformers.tokenization_utils_base import PreTrainedTokenizerBase

from services.planner.backends.lvp.errors import ModelFilesError
from services.planner.backends.lvp.layout import EXPECTED_LAYOUTS, Layout, ModelFiles, locate
from services.planner.backends.lvp.weights import UnreadableFile, Weights

CONFIG_DIR = Path(__file__).parent / "config"
"""The real Wan 2.1 I2V 14B 480P configs; tests pass a folder of tiny ones instead."""
LIGHTNING_SECTION, DIT_PREFIX = "state_dict", "model."
PARTS: dict[str, type[ModelMixin] | type[PreTrainedModel]] = {
    "transformer": WanTransformer3DModel,
    "vae": AutoencoderKLWan,
    "text_encoder": UMT5EncoderModel,
    "image_encoder": CLIPVisionModelWithProjection,
}
"""Each part's class; its config is `<config_dir>/<part>/config.json`, its weights `<model_dir>/<part>/`."""
_SHOWN = 5


@dataclass
class LvpModels:
    """Every module of the planner, loaded and in eval mode."""

    transformer: WanTransformer3DModel
    vae: AutoencoderKLWan
    text_encoder: UMT5EncoderModel
    tokenizer: PreTrainedTokenizerBase
    image_encoder: CLIPVisionModelWithProjection


def transformer_weights(files: ModelFiles, trust_pickle: bool = False) -> Weights:
    """DiT tensors in diffusers naming: the `model.` keys of the Lightning checkpoint through diffusers'
    converter, or the diffusers folder as it is."""
    if files.layout is Layout.DIFFUSERS:
        return Weights.from_safetensors(files.transformer)
    original = Weights.from_torch(files.transformer, LIGHTNING_SECTION, DIT_PREFIX, trust_pickle)
    return original.renamed(convert_wan_transformer_to_diffusers)


def vae_weights(files: ModelFiles, trust_pickle: bool = False) -> Weights:
    """VAE tensors in diffusers naming."""
    if files.layout is Layout.DIFFUSERS:
        return Weights.from_safetensors(files.vae)
    return Weights.from_torch(files.vae, trust_pickle=trust_pickle).renamed(convert_wan_vae_to_diffusers)


def empty_module(cls: type[ModelMixin] | type[PreTrainedModel], config_dir: Path) -> torch.nn.Module:
    """`cls` built from `config_dir/config.json` with parameters on the meta device (buffers real)."""
    with init_empty_weights():
        if issubclass(cls, ModelMixin):
            return cls.from_config(cls.load_config(config_dir))
        return cls(cls.config_class.from_pretrained(config_dir))


def _tied_aliases(module: torch.nn.Module) -> dict[str, str]:
    """{alias: source} of weights a transformers model ties (UMT5's `encoder.embed_tokens` is `shared`)."""
    tied = getattr(module, "_tied_weights_keys", None)
    return dict(tied) if isinstance(tied, dict) else {}


def _names(names: set[str]) -> str:
    shown = ", ".join(sorted(names)[:_SHOWN])
    return shown + (f" and {len(names) - _SHOWN} more" if len(names) > _SHOWN else "")


def key_problems(module: torch.nn.Module, weights: Weights) -> list[str]:
    """One line per kind of mismatch between the module's state dict and the file's tensors."""
    aliases = _tied_aliases(module)  # a file may hold a tied alias or not: it is read from its source either way
    expected = {name: tuple(tensor.shape) for name, tensor in module.state_dict().items() if name not in aliases}
    found = {name: shape for name, shape in weights.shapes.items() if name not in aliases}
    missing = expected.keys() - found.keys()
    unexpected = found.keys() - expected.keys()
    wrong = {name for name in expected.keys() & found.keys() if expected[name] != found[name]}
    problems: list[str] = []
    if missing:
        problems.append(f"{weights.label}: {len(missing)} tensors missing: {_names(missing)}")
    if unexpected:
        problems.append(f"{weights.label}: {len(unexpected)} unexpected tensors: {_names(unexpected)}")
    for name in sorted(wrong)[:_SHOWN]:
        problems.append(
            f"{weights.label}: {name} has shape {list(weights.shapes[name])}, the config wants {list(expected[name])}"
        )
    return problems


def fp32_rule(module: torch.nn.Module, dtype: torch.dtype) -> Callable[[str], torch.dtype]:
    """The dtype of each tensor: `dtype`, except in the modules the class keeps in float32 (diffusers keeps
    Wan's norms, time embedder and modulation tables in float32 whatever the model's dtype)."""
    keep = getattr(module, "_keep_in_fp32_modules", None) if isinstance(module, ModelMixin) else None
    keep = set(keep or ())
    return lambda name: torch.float32 if keep.intersection(name.split(".")) else dtype


def materialize(module: torch.nn.Module, weights: Weights, device: torch.device, dtype: torch.dtype) -> None:
    """Load every tensor into `module` (strict, by assignment: no second copy), then move its buffers."""
    dtype_for = fp32_rule(module, dtype)
    aliases = _tied_aliases(module)
    state = {name: weights.read(name, device, dtype_for) for name in weights.shapes if name not in aliases}
    state |= {alias: state[source] for alias, source in aliases.items()}
    module.load_state_dict(state, strict=True, assign=True)
    if isinstance(module, PreTrainedModel):
        module.tie_weights()
    module.to(device).eval().requires_grad_(False)


def weight_sources(model_dir: Path | None, files: ModelFiles, trust_pickle: bool = False) -> dict[str, Weights]:
    """Every part's tensors in diffusers/transformers naming, by part name (a key of PARTS); nothing read yet."""
    try:
        return {
            "transformer": transformer_weights(files, trust_pickle),
            "vae": vae_weights(files, trust_pickle),
            "text_encoder": Weights.from_safetensors(files.text_encoder),
            "image_encoder": Weights.from_safetensors(files.image_encoder),
        }
    except UnreadableFile as error:
        raise ModelFilesError(model_dir, [str(error)], EXPECTED_LAYOUTS) from error


def checked_modules(
    model_dir: Path | None, sources: dict[str, Weights], config_dir: Path, other_problems: list[str]
) -> dict[str, torch.nn.Module]:
    """Empty modules of every part, built from `config_dir/<part>/config.json`; raises one ModelFilesError with
    every key or shape mismatch (and `other_problems`) if there is any."""
    modules = {part: empty_module(cls, config_dir / part) for part, cls in PARTS.items()}
    problems = [line for part, module in modules.items() for line in key_problems(module, sources[part])]
    if problems or other_problems:
        raise ModelFilesError(model_dir, problems + other_problems, EXPECTED_LAYOUTS)
    return modules


def load_models(
    model_dir: Path | None,
    *,
    config_dir: Path = CONFIG_DIR,
    device: torch.device,
    dtype: torch.dtype,
    encoder_device: torch.device | None = None,
    trust_pickle: bool = False,
) -> LvpModels:
    """Load the planner from `model_dir`. The transformer and the encoders run in `dtype`, the VAE in float32;
    the text and image encoders live on `encoder_device` (default `device`). Raises one ModelFilesError that
    names every missing or mismatched file before any weight is read."""
    files = locate(model_dir)
    sources = weight_sources(model_dir, files, trust_pickle)
    tokenizer, tokenizer_problems = None, []
    try:
        tokenizer = AutoTokenizer.from_pretrained(files.tokenizer, local_files_only=True)
    except (OSError, ValueError) as error:
        tokenizer_problems.append(f"{files.tokenizer}: not a tokenizer folder ({error})")
    modules = checked_modules(model_dir, sources, config_dir, tokenizer_problems)
    encoder_device = encoder_device or device
    placement = {
        "transformer": (device, dtype),
        "vae": (device, torch.float32),
        "text_encoder": (encoder_device, dtype),
        "image_encoder": (encoder_device, dtype),
    }
    for part, module in modules.items():
        materialize(module, sources[part], *placement[part])
    return LvpModels(
        modules["transformer"], modules["vae"], modules["text_encoder"], tokenizer, modules["image_encoder"]
    )
