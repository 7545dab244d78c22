"""Original Wan key names for a diffusers state dict, found by running diffusers' own converters in reverse.

No key map is written here. The rename pairs are read out of the converter's source (its dict literals,
its `str.replace(a, b)` calls with literal arguments and its `if key == a: out[b] = ...` branches), every
candidate original name is built by undoing some of those renames in a diffusers key, and a candidate is kept
only when the converter itself maps it back to exactly that diffusers key.

Several originals can map to one diffusers name (the converter also keeps unknown keys unchanged, and
both `modulation` and `head.modulation` become `scale_shift_table`), so the pick among survivors is:
a name that diffusers lists as a checkpoint marker (`CHECKPOINT_KEY_NAMES`), else the one with the most
renames undone (`self_attn.q`, not the half-undone `attn1.q`), else the shortest.
"""

import ast
import inspect
import re
import textwrap
from collections.abc import Callable, Iterable

import torch
from diffusers.loaders import single_file_utils

Converter = Callable[[dict[str, torch.Tensor]], dict[str, torch.Tensor]]
_NUMERIC_GROUP = re.compile(r"(?<=\.)\d+\.[a-z_]+\.\d+(?=\.)")
_MAX_INDEX = 16


def _literal(node: ast.AST) -> str | None:
    return node.value if isinstance(node, ast.Constant) and isinstance(node.value, str) else None


def rename_pairs(converter: Callable[..., object]) -> list[tuple[str, str]]:
    """(original fragment, diffusers fragment) pairs in the converter's source, in source order."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(converter)))
    pairs: list[tuple[str, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values, strict=True):
                old, new = (_literal(key) if key else None), _literal(value)
                if old and new:
                    pairs.append((old, new))
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "replace":
            if len(node.args) == 2 and (old := _literal(node.args[0])) and (new := _literal(node.args[1])):
                pairs.append((old, new))
        elif isinstance(node, ast.If) and isinstance(node.test, ast.Compare) and len(node.test.comparators) == 1:
            old = _literal(node.test.comparators[0]) if isinstance(node.test.ops[0], ast.Eq) else None
            targets = [statement.targets[0] for statement in node.body if isinstance(statement, ast.Assign)]
            pairs += [
                (old, new)
                for target in targets
                if old and isinstance(target, ast.Subscript)
                if (new := _literal(target.slice))
            ]
    return pairs


def _undo_steps(name: str, pairs: list[tuple[str, str]]) -> Iterable[str]:
    """Names one undone rename away: a diffusers fragment put back to its original, or an
    `<block>.<list>.<index>` group folded into one flat index (the VAE decoder's regrouping)."""
    for old, new in pairs:
        if new in name:
            yield name.replace(new, old)
    for match in _NUMERIC_GROUP.finditer(name):
        for index in range(_MAX_INDEX):
            yield name[: match.start()] + str(index) + name[match.end() :]


def _convert_one(converter: Converter, name: str) -> str:
    converted = converter({name: torch.empty(0)})
    return next(iter(converted)) if len(converted) == 1 else ""


def original_names(converter: Converter, diffusers_keys: Iterable[str], depth: int = 3) -> dict[str, str]:
    """{diffusers key: original key}; raises if some key has no preimage under the converter."""
    pairs = rename_pairs(converter)
    markers = {
        key
        for value in single_file_utils.CHECKPOINT_KEY_NAMES.values()
        for key in ([value] if isinstance(value, str) else value)
    }
    result: dict[str, str] = {}
    for target in diffusers_keys:
        undone = {target: 0}
        frontier = {target}
        for level in range(1, depth + 1):
            frontier = {step for name in frontier for step in _undo_steps(name, pairs)} - undone.keys()
            undone |= dict.fromkeys(frontier, level)
        found = [name for name in undone if _convert_one(converter, name) == target]
        if not found:
            raise KeyError(f"no original name maps to {target!r}")
        result[target] = min(found, key=lambda name: (name not in markers, -undone[name], len(name), name))
    return result


def to_original(converter: Converter, state_dict: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The same tensors under their original Wan names (a new dict; `state_dict` is left as it is)."""
    names = original_names(converter, state_dict)
    original = {names[key]: tensor for key, tensor in state_dict.items()}
    if len(original) != len(state_dict):
        raise ValueError("two diffusers keys share one original name")
    return original
