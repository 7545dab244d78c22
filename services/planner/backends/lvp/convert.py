"""`lvp convert`: turn the original release files into a diffusers-format folder of safetensors shards, once,
so that later worker starts read memory-mapped tensors straight to the GPU instead of unpickling 66 GB."""

import argparse
import json
import os
import shutil
import sys
from pathlib import Path

import torch
from safetensors.torch import save_file

from services.planner.backends.lvp.errors import ModelFilesError
from services.planner.backends.lvp.layout import (
    EXPECTED_LAYOUTS,
    IMAGE_ENCODER_DIR,
    TEXT_ENCODER_DIR,
    TOKENIZER_DIR,
    TRANSFORMER_DIR,
    VAE_DIR,
    Layout,
    locate,
)
from services.planner.backends.lvp.loader import CONFIG_DIR, checked_modules, fp32_rule, weight_sources
from services.planner.backends.lvp.weights import DtypeFor, Weights
from shared.settings import get_settings

WEIGHTS_STEM = "diffusion_pytorch_model"
DTYPES = {"bfloat16": torch.bfloat16, "float16": torch.float16, "float32": torch.float32}
CPU = torch.device("cpu")


def _plan_shards(weights: Weights, dtype_for: DtypeFor, shard_bytes: int) -> list[list[str]]:
    """Names grouped into shards of at most `shard_bytes` (a bigger tensor gets a shard of its own)."""
    shards: list[list[str]] = [[]]
    size = 0
    for name in sorted(weights.shapes):
        count = 1
        for dim in weights.shapes[name]:
            count *= dim
        nbytes = count * dtype_for(name).itemsize
        if shards[-1] and size + nbytes > shard_bytes:
            shards.append([])
            size = 0
        shards[-1].append(name)
        size += nbytes
    return shards


def write_shards(weights: Weights, folder: Path, dtype_for: DtypeFor, shard_bytes: int) -> list[Path]:
    """`folder/diffusion_pytorch_model.safetensors`, or numbered shards plus the index diffusers reads.
    One shard's tensors are in memory at a time."""
    folder.mkdir(parents=True, exist_ok=True)
    shards = _plan_shards(weights, dtype_for, shard_bytes)
    if len(shards) == 1:
        names = [f"{WEIGHTS_STEM}.safetensors"]
    else:
        names = [f"{WEIGHTS_STEM}-{i + 1:05d}-of-{len(shards):05d}.safetensors" for i in range(len(shards))]
    weight_map: dict[str, str] = {}
    total = 0
    for file_name, shard in zip(names, shards):
        tensors = {name: weights.read(name, CPU, dtype_for).contiguous() for name in shard}
        save_file(tensors, folder / file_name, metadata={"format": "pt"})
        total += sum(tensor.numel() * tensor.element_size() for tensor in tensors.values())
        weight_map |= dict.fromkeys(shard, file_name)
        print(f"wrote {folder / file_name}", flush=True)
    if len(shards) > 1:
        index = {"metadata": {"total_size": total}, "weight_map": weight_map}
        (folder / f"{WEIGHTS_STEM}.safetensors.index.json").write_text(json.dumps(index, indent=2))
    return [folder / name for name in names]


def _link_tree(source: Path, target: Path) -> None:
    """Copy a folder, hard-linking files where the filesystem allows (the encoders are ~16 GB)."""

    def link_or_copy(src: str, dst: str) -> None:
        try:
            os.link(src, dst)
        except OSError:
            shutil.copy2(src, dst)

    shutil.copytree(source, target, copy_function=link_or_copy)


def convert(
    model_dir: Path | None,
    out: Path,
    *,
    config_dir: Path = CONFIG_DIR,
    dtype: torch.dtype = torch.bfloat16,
    shard_bytes: int = 5 * 2**30,
    trust_pickle: bool = False,
) -> Path:
    """Write the diffusers-format folder `out` from the original layout in `model_dir`: the transformer in
    `dtype` (its float32 modules stay float32), the VAE in float32, the encoders and tokenizer as they are.
    Every tensor is checked against the configs first; `out` appears only when complete."""
    if out.exists():
        raise FileExistsError(f"{out} exists; remove it or choose another --out")
    files = locate(model_dir)
    if files.layout is Layout.DIFFUSERS:
        raise ModelFilesError(model_dir, ["already in the diffusers layout: nothing to convert"], EXPECTED_LAYOUTS)
    sources = weight_sources(model_dir, files, trust_pickle)
    modules = checked_modules(model_dir, sources, config_dir, [])
    partial = out.with_name(out.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    for part, part_dtype in ((TRANSFORMER_DIR, dtype), (VAE_DIR, torch.float32)):
        write_shards(sources[part], partial / part, fp32_rule(modules[part], part_dtype), shard_bytes)
        shutil.copy2(config_dir / part / "config.json", partial / part / "config.json")
    for part, source in (
        (TEXT_ENCODER_DIR, files.text_encoder),
        (IMAGE_ENCODER_DIR, files.image_encoder),
        (TOKENIZER_DIR, files.tokenizer),
    ):
        _link_tree(source, partial / part)
    partial.rename(out)
    return out


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.add_argument(
        "--model-dir", type=Path, default=None, help="folder in the original layout (default: LVP_MODEL_DIR)"
    )
    parser.add_argument("--out", type=Path, required=True, help="diffusers-format folder to create")
    parser.add_argument("--dtype", choices=sorted(DTYPES), default="bfloat16", help="transformer weights dtype")
    parser.add_argument("--shard-size-gb", type=float, default=5.0, help="largest safetensors shard, GiB")
    parser.add_argument(
        "--config-dir",
        type=Path,
        default=CONFIG_DIR,
        help="folder of the parts' config.json files (default: the shipped Wan 2.1 I2V 14B 480P)",
    )
    parser.add_argument(
        "--trust-pickle",
        action="store_true",
        help="allow Python objects in the checkpoint's pickle (runs code from the file: trusted only)",
    )
    return parser


def run(args: argparse.Namespace) -> int:
    """0 on success, 2 when the files are missing or mismatched or `--out` exists."""
    model_dir = args.model_dir or get_settings().model_dir
    try:
        out = convert(
            model_dir,
            args.out,
            config_dir=args.config_dir,
            dtype=DTYPES[args.dtype],
            shard_bytes=int(args.shard_size_gb * 2**30),
            trust_pickle=args.trust_pickle,
        )
    except (ModelFilesError, FileExistsError) as error:
        print(f"lvp convert: {error}", file=sys.stderr)
        return 2
    print(f"converted {model_dir} -> {out}; set LVP_MODEL_DIR={out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """`lvp convert [--model-dir DIR] --out DIR [--dtype bfloat16] [--shard-size-gb 5] [--config-dir DIR]
    [--trust-pickle]`. Mounted in `lvp` with `add_arguments` and `run`."""
    return run(add_arguments(argparse.ArgumentParser(prog="lvp convert", description=__doc__)).parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
