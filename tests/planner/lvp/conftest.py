"""Tiny LVP models of the real classes, written once per session in the original release layout."""

from pathlib import Path

import pytest
import torch

from services.planner.backends.lvp.backend import LvpBackend
from tests.planner.lvp.tiny import TinyModels, build_models, save_original_layout, write_configs

# Tiny models gain nothing from intra-op threads, and on a loaded 2-core machine the thread handoffs made one
# 49-frame stage take 12 s instead of 1 s.
torch.set_num_threads(1)

SIZE = 32
"""Tiny frames, pixels: 32 x 32 -> 4 x 4 latents -> 2 x 2 tokens per latent frame."""


@pytest.fixture(scope="session")
def tiny_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("lvp")


@pytest.fixture(scope="session")
def config_dir(tiny_root: Path) -> Path:
    return write_configs(tiny_root / "config")


@pytest.fixture(scope="session")
def tiny_models() -> TinyModels:
    return build_models(seed=0)


@pytest.fixture(scope="session")
def original_dir(tiny_root: Path, tiny_models: TinyModels) -> Path:
    return save_original_layout(tiny_models, tiny_root / "original")


@pytest.fixture(scope="session")
def backend(original_dir: Path, config_dir: Path) -> LvpBackend:
    return LvpBackend.load(original_dir, config_dir=config_dir, device="cpu", dtype="float32", width=SIZE, height=SIZE)
