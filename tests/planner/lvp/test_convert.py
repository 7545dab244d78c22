"""`lvp convert` on the tiny original layout, and a load of its output."""

import json
from pathlib import Path

import pytest
import torch
from safetensors import safe_open

from services.planner.backends.lvp.convert import main
from services.planner.backends.lvp.loader import load_models
from tests.planner.lvp.tiny import TinyModels, assert_same_tensors

CPU = torch.device("cpu")


def test_convert_writes_shards_that_load_to_the_same_tensors(
    tmp_path: Path, original_dir: Path, config_dir: Path, tiny_models: TinyModels
) -> None:
    out = tmp_path / "diffusers"
    code = main(
        [
            "--model-dir",
            str(original_dir),
            "--out",
            str(out),
            "--config-dir",
            str(config_dir),
            "--dtype",
            "float32",
            "--shard-size-gb",
            str(20_000 / 2**30),
        ]
    )
    assert code == 0
    index = json.loads((out / "transformer" / "diffusion_pytorch_model.safetensors.index.json").read_text())
    shards = sorted(set(index["weight_map"].values()))
    assert len(shards) > 1 and all((out / "transformer" / shard).is_file() for shard in shards)
    assert (out / "transformer" / "config.json").is_file() and (out / "vae" / "config.json").is_file()
    assert not (tmp_path / "diffusers.partial").exists()

    loaded = load_models(out, config_dir=config_dir, device=CPU, dtype=torch.float32)
    for part, expected in tiny_models.state_dicts().items():
        assert_same_tensors(expected, getattr(loaded, part).state_dict())


def test_bfloat16_conversion_keeps_float32_modules(tmp_path: Path, original_dir: Path, config_dir: Path) -> None:
    out = tmp_path / "diffusers"
    assert main(["--model-dir", str(original_dir), "--out", str(out), "--config-dir", str(config_dir)]) == 0
    with safe_open(out / "transformer" / "diffusion_pytorch_model.safetensors", framework="pt") as handle:
        assert handle.get_tensor("blocks.0.ffn.net.0.proj.weight").dtype == torch.bfloat16
        assert handle.get_tensor("blocks.0.scale_shift_table").dtype == torch.float32


def test_convert_refuses_an_existing_output_and_a_diffusers_input(
    tmp_path: Path, original_dir: Path, config_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "diffusers"
    args = ["--model-dir", str(original_dir), "--out", str(out), "--config-dir", str(config_dir)]
    assert main(args) == 0
    assert main(args) == 2
    assert "exists" in capsys.readouterr().err
    assert main(["--model-dir", str(out), "--out", str(tmp_path / "again"), "--config-dir", str(config_dir)]) == 2
    assert "already in the diffusers layout" in capsys.readouterr().err
