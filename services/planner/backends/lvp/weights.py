"""Named tensors read lazily from a checkpoint file or a folder of safetensors shards, and renamed by
diffusers' own key converters without touching the data."""

import pickle
from collections.abc import Callable
from pathlib import Path

import torch
from safetensors import safe_open

Converter = Callable[[dict[str, torch.Tensor]], dict[str, torch.Tensor]]
DtypeFor = Callable[[str], torch.dtype]


class UnreadableFile(Exception):
    """A file that exists but cannot be read as tensors."""

    def __init__(self, path: Path, reason: str) -> None:
        super().__init__(f"{path}: {reason}")
        self.path, self.reason = path, reason


class Weights:
    """Tensors by name; `shapes` is known without reading data, `read` loads one tensor."""

    def __init__(
        self, label: str, shapes: dict[str, tuple[int, ...]], reader: Callable[[str, torch.device], torch.Tensor]
    ) -> None:
        """`reader(name, device)` returns the tensor, on `device` where the format can read it there."""
        self.label = label
        """The file or folder the tensors come from, for error messages."""
        self.shapes = shapes
        self._reader = reader

    @classmethod
    def from_safetensors(cls, folder: Path) -> "Weights":
        """All `*.safetensors` files of `folder` (one file or shards); tensors are read straight to the device."""
        owner: dict[str, Path] = {}
        shapes: dict[str, tuple[int, ...]] = {}
        for path in sorted(folder.glob("*.safetensors")):
            try:
                with safe_open(path, framework="pt") as handle:
                    for name in handle.keys():  # noqa: SIM118 (safe_open is no mapping)
                        owner[name] = path
                        shapes[name] = tuple(handle.get_slice(name).get_shape())
            except Exception as error:  # safetensors raises its own error types for a corrupt header
                raise UnreadableFile(path, f"not a safetensors file ({error})") from error

        def read(name: str, device: torch.device) -> torch.Tensor:
            with safe_open(owner[name], framework="pt", device=str(device)) as handle:
                return handle.get_tensor(name)

        return cls(str(folder), shapes, read)

    @classmethod
    def from_torch(
        cls, path: Path, section: str | None = None, prefix: str = "", trust_pickle: bool = False
    ) -> "Weights":
        """A `torch.save` file, memory-mapped. `section` picks a sub-dict (a Lightning checkpoint's
        "state_dict"); only keys starting with `prefix` are kept, without it. Arbitrary pickled objects are
        refused unless `trust_pickle` (they can run code when loaded)."""
        try:
            loaded = torch.load(path, map_location="cpu", mmap=True, weights_only=not trust_pickle)
        except pickle.UnpicklingError as error:
            raise UnreadableFile(
                path,
                "holds Python objects besides tensors; if the file is trusted, run `lvp convert --trust-pickle` once",
            ) from error
        except (RuntimeError, OSError) as error:
            raise UnreadableFile(path, f"not a torch checkpoint ({error})") from error
        tensors = loaded.get(section) if section else loaded
        if not isinstance(tensors, dict):
            raise UnreadableFile(path, f"no {section!r} dict inside" if section else "not a dict of tensors")
        kept = {
            name[len(prefix) :]: tensor
            for name, tensor in tensors.items()
            if name.startswith(prefix) and isinstance(tensor, torch.Tensor)
        }
        return cls(
            str(path), {name: tuple(tensor.shape) for name, tensor in kept.items()}, lambda name, device: kept[name]
        )

    def renamed(self, converter: Converter) -> "Weights":
        """The same tensors under the names `converter` gives them. The converter sees one empty marker tensor
        per name (it empties the dict it is given, and must not touch data); names map back by identity."""
        markers = {name: torch.empty(0) for name in self.shapes}
        by_marker = {id(marker): name for name, marker in markers.items()}
        converted = converter(dict(markers))
        source = {new: by_marker[id(marker)] for new, marker in converted.items() if id(marker) in by_marker}
        if len(source) != len(converted) or len(set(source.values())) != len(self.shapes):
            raise UnreadableFile(Path(self.label), "the key converter merged, split or changed tensors")
        return Weights(
            self.label,
            {new: self.shapes[old] for new, old in source.items()},
            lambda name, device: self._reader(source[name], device),
        )

    def read(self, name: str, device: torch.device, dtype_for: DtypeFor) -> torch.Tensor:
        """One tensor on `device`; floating tensors cast to `dtype_for(name)` (cast and copy in one pass)."""
        tensor = self._reader(name, device)
        dtype = dtype_for(name) if tensor.is_floating_point() else tensor.dtype
        return tensor.to(device=device, dtype=dtype)
