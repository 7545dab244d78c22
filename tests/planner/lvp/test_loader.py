"""The real loader on tiny models saved in the original LVP layout: every tensor under its name, exact values."""

import shutil
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file, save_file

from services.planner.backends.lvp.errors import ModelFilesError
from services.planner.backends.lvp.loader import load_models
from tests.planner.lvp.tiny import TinyModels, assert_same_tensors

CPU = torch.device("cpu")


def test_original_layout_loads_every_tensor_exactly(
    original_dir: Path, config_dir: Path, tiny_models: TinyModels
) -> None:
    loaded = load_models(original_dir, config_dir=config_dir, device=CPU, dtype=torch.float32)
    for part, expected in tiny_models.state_dicts().items():
        assert_same_tensors(expected, getattr(loaded, part).state_dict())
    assert loaded.tokenizer("a hand").input_ids == [3, 4, 1]


def test_the_checkpoint_holds_original_wan_names(original_dir: Path) -> None:
    """The layout under test is the release's: `model.` + original Wan naming, other Lightning keys beside it."""
    state = torch.load(original_dir / "lvp_14B.ckpt", weights_only=True)["state_dict"]
    for name in (
        "model.head.modulation",
        "model.blocks.0.self_attn.q.weight",
        "model.blocks.0.modulation",
        "model.blocks.0.cross_attn.k_img.weight",
        "model.img_emb.proj.1.weight",
        "model.head.head.weight",
        "vae.encoder.conv1.weight",
    ):
        assert name in state
    vae = torch.load(original_dir / "Wan2.1_VAE.pth", weights_only=True)
    assert "decoder.upsamples.4.shortcut.weight" in vae and "encoder.middle.1.to_qkv.weight" in vae


def test_bfloat16_keeps_the_modules_diffusers_keeps_in_float32(original_dir: Path, config_dir: Path) -> None:
    loaded = load_models(original_dir, config_dir=config_dir, device=CPU, dtype=torch.bfloat16)
    transformer = loaded.transformer.state_dict()
    assert transformer["blocks.0.attn1.to_q.weight"].dtype == torch.bfloat16
    assert transformer["scale_shift_table"].dtype == torch.float32
    assert transformer["condition_embedder.time_embedder.linear_1.weight"].dtype == torch.float32
    assert next(loaded.vae.parameters()).dtype == torch.float32


def test_missing_files_are_all_named_in_one_error(tmp_path: Path, original_dir: Path, config_dir: Path) -> None:
    model_dir = tmp_path / "model"
    shutil.copytree(original_dir, model_dir)
    (model_dir / "Wan2.1_VAE.pth").unlink()
    shutil.rmtree(model_dir / "tokenizer")
    with pytest.raises(ModelFilesError) as caught:
        load_models(model_dir, config_dir=config_dir, device=CPU, dtype=torch.float32)
    assert len(caught.value.problems) == 2
    assert "Wan2.1_VAE.pth: file not found" in str(caught.value)
    assert "tokenizer: folder not found" in str(caught.value)
    assert "Expected one of two layouts" in str(caught.value)


def test_a_missing_tensor_and_a_wrong_shape_name_their_files(
    tmp_path: Path, original_dir: Path, config_dir: Path
) -> None:
    model_dir = tmp_path / "model"
    shutil.copytree(original_dir, model_dir)
    checkpoint = torch.load(model_dir / "lvp_14B.ckpt", weights_only=True)
    del checkpoint["state_dict"]["model.blocks.1.ffn.2.weight"]
    torch.save(checkpoint, model_dir / "lvp_14B.ckpt")
    vae = torch.load(model_dir / "Wan2.1_VAE.pth", weights_only=True)
    vae["conv1.bias"] = torch.zeros(3)
    torch.save(vae, model_dir / "Wan2.1_VAE.pth")
    with pytest.raises(ModelFilesError) as caught:
        load_models(model_dir, config_dir=config_dir, device=CPU, dtype=torch.float32)
    problems = caught.value.problems
    assert any("lvp_14B.ckpt: 1 tensors missing: blocks.1.ffn.net.2.weight" in line for line in problems)
    assert any("Wan2.1_VAE.pth: quant_conv.bias has shape [3]" in line for line in problems)


def test_a_pickle_with_objects_is_refused_unless_trusted(tmp_path: Path, original_dir: Path, config_dir: Path) -> None:
    model_dir = tmp_path / "model"
    shutil.copytree(original_dir, model_dir)
    checkpoint = torch.load(model_dir / "lvp_14B.ckpt", weights_only=True)
    checkpoint["hyper_parameters"] = Path("an object weights_only refuses")
    torch.save(checkpoint, model_dir / "lvp_14B.ckpt")
    with pytest.raises(ModelFilesError, match="--trust-pickle"):
        load_models(model_dir, config_dir=config_dir, device=CPU, dtype=torch.float32)
    load_models(model_dir, config_dir=config_dir, device=CPU, dtype=torch.float32, trust_pickle=True)


def test_wans_own_encoder_files_are_explained(tmp_path: Path, original_dir: Path, config_dir: Path) -> None:
    model_dir = tmp_path / "model"
    shutil.copytree(original_dir, model_dir)
    shutil.rmtree(model_dir / "text_encoder")
    (model_dir / "models_t5_umt5-xxl-enc-bf16.pth").write_bytes(b"")
    with pytest.raises(ModelFilesError, match="Wan's own encoder .pth files: they are not read"):
        load_models(model_dir, config_dir=config_dir, device=CPU, dtype=torch.float32)


def test_a_text_encoder_file_that_also_holds_the_tied_embedding_loads(
    tmp_path: Path, original_dir: Path, config_dir: Path, tiny_models: TinyModels
) -> None:
    model_dir = tmp_path / "model"
    shutil.copytree(original_dir, model_dir)
    shard = model_dir / "text_encoder" / "model.safetensors"
    tensors = load_file(shard)
    tensors["encoder.embed_tokens.weight"] = tensors["shared.weight"].clone()
    save_file(tensors, shard)
    loaded = load_models(model_dir, config_dir=config_dir, device=CPU, dtype=torch.float32)
    assert_same_tensors(tiny_models.text_encoder.state_dict(), loaded.text_encoder.state_dict())
