"""Write openapi/openapi.json (from the gateway app) and openapi/schemas/*.json (every artifact's JSON Schema).

python scripts/export_openapi.py          # write
python scripts/export_openapi.py --check  # exit 1 if the files differ from the code
"""

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from services.gateway.app import create_app  # noqa: E402
from shared.schemas.registry import DOCUMENTS, file_name  # noqa: E402
from shared.settings import Settings  # noqa: E402


def documents() -> dict[Path, str]:
    """Every exported file and the text it must hold."""
    app = create_app(Settings(redis_url="redis://unused", store="/nonexistent"))
    files = {ROOT / "openapi" / "openapi.json": app.openapi()}
    for schema, model in DOCUMENTS.items():
        document = model.model_json_schema(by_alias=True)
        document["$id"] = schema
        files[ROOT / "openapi" / "schemas" / file_name(schema)] = document
    return {path: json.dumps(doc, indent=2, sort_keys=True) + "\n" for path, doc in files.items()}


def main(argv: list[str]) -> int:
    stale = []
    for path, text in documents().items():
        if "--check" in argv:
            if not path.is_file() or path.read_text() != text:
                stale.append(str(path.relative_to(ROOT)))
            continue
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    if stale:
        print("out of date (run `make openapi`): " + ", ".join(stale), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
