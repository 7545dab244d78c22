"""openapi/ is generated from the code; this fails when someone changes one without the other."""

import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_exported_documents_match_the_code() -> None:
    result = subprocess.run(
        [sys.executable, "scripts/export_openapi.py", "--check"], cwd=ROOT, capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr


def _keys(node: object) -> Iterator[str]:
    if isinstance(node, dict):
        for key, value in node.items():
            yield key
            if key != "properties":  # a property may be named like a keyword
                yield from _keys(value)
            else:
                for child in value.values():
                    yield from _keys(child)
    elif isinstance(node, list):
        for item in node:
            yield from _keys(item)


def test_bounds_are_json_schema_keywords() -> None:
    # pydantic writes a bound it applies after a validator as "ge"/"le"/"gt"/"lt", which JSON Schema ignores.
    for path in sorted((ROOT / "openapi").rglob("*.json")):
        unknown = {"ge", "le", "gt", "lt"} & set(_keys(json.loads(path.read_text())))
        assert not unknown, f"{path.name} has {unknown}: write the bound before the validators (shared.schemas.common)"
