"""Request bodies that the routes parse themselves (to answer every malformed upload with a problem detail),
declared here so that the OpenAPI document still describes them."""

from typing import Any

from shared.schemas.plan import PlanRequest

_OPTION_FIELDS = {
    "robot": {"type": "string", "enum": ["franka_panda", "g1_inspire", "none"], "default": "franka_panda"},
    "seed": {"type": "integer", "minimum": 0, "maximum": 2**32 - 1},
    "steps": {"type": "integer", "minimum": 1, "maximum": 200, "default": 40},
    "text_guidance": {"type": "number", "minimum": 0, "maximum": 20, "default": 2.0},
    "history_guidance": {"type": "number", "minimum": 0, "maximum": 20, "default": 1.5},
    "history_frames": {"type": "integer", "enum": [1, 5, 9, 13, 17, 21], "default": 1},
    "intrinsics": {"type": "string", "description": 'JSON: {"fx": .., "fy": .., "cx": .., "cy": ..} (pixels)'},
    "calibration": {"type": "string", "description": 'JSON: {"rotation": [[..],[..],[..]], "translation": [..]}'},
    "hand": {"type": "string", "enum": ["right", "left"], "default": "right"},
    "table_height": {
        "type": "number",
        "description": "Table plane height (m, z in the robot frame); default: the robot's",
    },
    "samples": {
        "type": "integer",
        "minimum": 1,
        "maximum": 8,
        "default": 1,
        "description": "Candidates per stage (best-of-N), each scored; the best continues the plan.",
    },
}
_WEBHOOK_FIELDS = {
    "webhook": {
        "type": "string",
        "maxLength": 2048,
        "description": "http(s) URL that receives the status document, signed (Standard Webhooks), at each event "
        "of webhook_events; public addresses only unless LVP_WEBHOOK_ALLOW_PRIVATE=true.",
    },
    "webhook_events": {
        "type": "string",
        "default": "completed",
        "description": "Comma-separated, of start, stage, completed.",
    },
}
_DEPTH = {
    "type": "string",
    "format": "binary",
    "description": "Optional first-frame depth: 16-bit PNG in millimetres, the size of the image/video.",
}

EXTRA_SCHEMAS = (PlanRequest,)
"""Models referenced only from hand-declared bodies; app.py adds them to the document's components."""


def _body(required: list[str], properties: dict[str, Any], **other_content: dict[str, Any]) -> dict[str, Any]:
    """An `openapi_extra` request body: a multipart/form-data form, plus other media types."""
    form = {"schema": {"type": "object", "required": required, "properties": properties}}
    return {"requestBody": {"required": True, "content": {"multipart/form-data": form, **other_content}}}


PLAN_REQUEST_BODY = _body(
    ["image", "instruction"],
    {
        "image": {
            "type": "string",
            "format": "binary",
            "description": "PNG, JPEG or WebP; at most 20 MiB and 40 megapixels",
        },
        "instruction": {
            "type": "array",
            "minItems": 1,
            "maxItems": 8,
            "items": {"type": "string", "minLength": 1, "maxLength": 1000},
            "description": "One per stage, in stage order (repeat the field).",
        },
        "depth": _DEPTH,
        **_OPTION_FIELDS,
        **_WEBHOOK_FIELDS,
    },
    **{"application/json": {"schema": {"$ref": "#/components/schemas/PlanRequest"}}},
)

EXTRACTION_REQUEST_BODY = _body(
    ["video"],
    {
        "video": {
            "type": "string",
            "format": "binary",
            "description": (
                "MP4 or MOV; at most 200 MiB, 2000 frames, 3840 pixels a side; a video whose decoded frames exceed "
                "2 GiB is extracted at a reduced size (413 where that would leave under 240 pixels a side)"
            ),
        },
        "depth": _DEPTH,
        **{k: _OPTION_FIELDS[k] for k in ("robot", "intrinsics", "calibration", "hand", "table_height")},
        **_WEBHOOK_FIELDS,
    },
)
