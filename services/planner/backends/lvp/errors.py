"""Errors of the lvp backend. Each carries its data; the message quotes the bad values."""

from pathlib import Path

from shared.errors import LVPError


class ModelFilesError(LVPError):
    """The model folder lacks files, or a file's tensors do not match the shipped config.

    `problems` holds one line per missing or mismatched file; `layouts` is the expected folder layout."""

    status, title, slug = 500, "Model files missing or mismatched", "model-files"

    def __init__(self, model_dir: Path | None, problems: list[str], layouts: str) -> None:
        lines = "\n".join(f"  - {problem}" for problem in problems)
        super().__init__(
            f"LVP model folder {str(model_dir)!r} cannot be loaded:\n{lines}\n{layouts}",
            model_dir=str(model_dir),
            problems=problems,
        )
        self.problems = problems
