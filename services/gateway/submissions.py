"""Turn a POST body, multipart or JSON, into validated parts. Nothing is stored here."""

import base64
import binascii
import json
import re
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
from fastapi import Request
from pydantic import BaseModel, ValidationError
from starlette.datastructures import FormData, UploadFile

from services.gateway.body_limit import BodyTooLarge
from services.gateway.images import MAX_IMAGE_BYTES, check_size
from services.gateway.videos import MAX_VIDEO_BYTES
from shared.errors import BadRequest, FieldErrors, PayloadTooLarge, UnsupportedMedia
from shared.geometry import intrinsics_problem
from shared.schemas.common import Intrinsics
from shared.schemas.plan import WEBHOOK_FIELDS, ExtractionForm, PlanForm, PlanOptions, PlanRequest, Webhook
from shared.settings import Settings
from shared.webhook_targets import UnsafeWebhookTarget, resolve

JSON_FIELDS = ("intrinsics", "calibration")
DATA_URI = re.compile(r"^data:image/(png|jpeg|jpg|webp);base64,", re.IGNORECASE)
WHITESPACE = re.compile(r"\s+")
NOT_BASE64 = re.compile(r"[^A-Za-z0-9+/=]")
MAX_DEPTH_BYTES = MAX_IMAGE_BYTES
# Room for the other form fields besides the largest accepted files; base64 makes the JSON body 4/3 larger.
MAX_PLAN_FORM_BYTES = MAX_IMAGE_BYTES + MAX_DEPTH_BYTES + 1024 * 1024
MAX_EXTRACTION_FORM_BYTES = MAX_VIDEO_BYTES + MAX_DEPTH_BYTES + 1024 * 1024
MAX_JSON_BYTES = MAX_IMAGE_BYTES * 4 // 3 + 1024 * 1024
ROTATION_TOLERANCE = 1e-3
"""Largest |M^T M - I| (max entry) and |det M - 1| of a calibration rotation: the executor's
(services/executor/alignment.py), checked here so that a plan is refused at once instead of failing at its end."""


def check_intrinsics(intrinsics: Intrinsics, width: int, height: int, where: str = "") -> None:
    """Intrinsics for a `width` x `height` image (the uploaded image or video, or `where` they were mapped to) that
    cannot be its pinhole's (shared.geometry.intrinsics_problem) fail the request with the field named."""
    problem = intrinsics_problem(intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy, width, height)
    if problem is not None:
        raise FieldErrors([{"field": "intrinsics", "message": where + problem}])


@dataclass(frozen=True)
class Submission:
    """A plan request: the uploaded image, one instruction per stage, options, and an optional depth map."""

    image: bytes
    instructions: list[str]
    options: PlanOptions
    depth: bytes | None = None
    webhook: Webhook | None = None


@dataclass(frozen=True)
class ExtractionSubmission:
    video: bytes
    options: PlanOptions
    depth: bytes | None = None
    webhook: Webhook | None = None


def _media_type(request: Request) -> str:
    return request.headers.get("content-type", "").split(";")[0].strip().lower()


async def read_plan_submission(request: Request) -> Submission:
    media = _media_type(request)
    if media == "multipart/form-data":
        form = await _form(request)
        image = await _file(form, "image", MAX_IMAGE_BYTES, required=True)
        depth = await _file(form, "depth", MAX_DEPTH_BYTES, required=False)
        parsed = _validate(
            PlanForm,
            {"instruction": form.getlist("instruction"), **_text_fields(form, skip=("image", "depth", "instruction"))},
        )
        assert image is not None
        return Submission(
            image=image,
            instructions=parsed.instruction,
            options=_checked(parsed.options()),
            depth=depth,
            webhook=parsed.webhook_target(),
        )
    if media == "application/json":
        return await _from_json(request)
    raise UnsupportedMedia(f"send multipart/form-data or application/json, not {media or 'no content type'}")


async def read_extraction_submission(request: Request) -> ExtractionSubmission:
    media = _media_type(request)
    if media != "multipart/form-data":
        raise UnsupportedMedia(f"send multipart/form-data with a video file, not {media or 'no content type'}")
    form = await _form(request)
    video = await _file(form, "video", MAX_VIDEO_BYTES, required=True)
    depth = await _file(form, "depth", MAX_DEPTH_BYTES, required=False)
    parsed = _validate(ExtractionForm, _text_fields(form, skip=("video", "depth")))
    assert video is not None
    return ExtractionSubmission(
        video=video,
        options=_checked(PlanOptions(**parsed.model_dump(exclude=WEBHOOK_FIELDS))),
        depth=depth,
        webhook=parsed.webhook_target(),
    )


def check_webhook(webhook: Webhook | None, settings: Settings) -> None:
    """Refuse a webhook whose host does not resolve, or resolves to an address the service does not send to.
    Blocking (a name lookup): run it in the thread pool."""
    if webhook is None:
        return
    try:
        resolve(webhook.url, settings.webhook_allow_private)
    except UnsafeWebhookTarget as exc:
        raise FieldErrors([{"field": "webhook", "message": exc.detail}]) from None


async def _form(request: Request) -> FormData:
    try:
        return await request.form(max_files=4, max_fields=64)
    except BodyTooLarge:
        raise
    except Exception as exc:  # starlette raises several types for a malformed body; all are the client's fault
        raise BadRequest(f"malformed multipart body: {exc}") from None


async def _file(form: FormData, field: str, limit: int, required: bool) -> bytes | None:
    parts = form.getlist(field)
    if not parts:
        if required:
            raise FieldErrors([{"field": field, "message": f"a {field} file is required"}])
        return None
    if len(parts) > 1:
        raise FieldErrors([{"field": field, "message": "give this file only once"}])
    if not isinstance(parts[0], UploadFile):
        raise FieldErrors([{"field": field, "message": "must be a file upload, not a text field"}])
    data = await parts[0].read(limit + 1)
    check_size(len(data), limit, what=field)
    return data


def _text_fields(form: FormData, skip: tuple[str, ...]) -> dict[str, object]:
    fields: dict[str, object] = {}
    for key in form:
        if key in skip:
            continue
        values = form.getlist(key)
        if len(values) != 1 or not isinstance(values[0], str):
            raise FieldErrors([{"field": key, "message": "give this field once, as text"}])
        fields[key] = _parse_json_field(key, values[0]) if key in JSON_FIELDS else values[0]
    return fields


M = TypeVar("M", bound=BaseModel)


def _validate(model: type[M], fields: object) -> M:
    try:
        return model.model_validate(fields)
    except ValidationError as exc:
        raise FieldErrors.of(exc.errors(include_url=False)) from None


def _checked(options: PlanOptions) -> PlanOptions:
    """`options`, once its calibration (if any) is a rotation."""
    if options.calibration is None:
        return options
    m = np.asarray(options.calibration.rotation)
    with np.errstate(all="ignore"):  # entries near 1e308 overflow to inf, which fails the test as it should
        orthonormality, det = float(np.abs(m.T @ m - np.eye(3)).max()), float(np.linalg.det(m))
    if not orthonormality <= ROTATION_TOLERANCE or not abs(det - 1.0) <= ROTATION_TOLERANCE:
        raise FieldErrors(
            [
                {
                    "field": "calibration.rotation",
                    "message": f"must be a rotation matrix (orthonormal, det +1): |M^T M - I| = "
                    f"{orthonormality:.3g}, det = {det:.6g}",
                }
            ]
        )
    return options


def _loads(text: str | bytes) -> object:
    """JSON with numbers only where numbers are (no NaN or Infinity); ValueError for anything else, a nesting too
    deep to parse included."""
    try:
        return json.loads(text, parse_constant=_reject_constant)
    except RecursionError:
        raise ValueError("nested too deeply") from None


def _parse_json_field(key: str, text: str) -> object:
    try:
        return _loads(text)
    except ValueError as exc:
        raise FieldErrors([{"field": key, "message": f"is not valid JSON ({exc})"}]) from None


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number")


async def _json_body(request: Request) -> bytes:
    """The body, counted as it arrives: a JSON body has a lower limit than the route's multipart one."""
    body = bytearray()
    async for chunk in request.stream():
        body += chunk
        if len(body) > MAX_JSON_BYTES:
            raise PayloadTooLarge(f"a JSON request body is at most {MAX_JSON_BYTES / 2**20:.1f} MiB")
    return bytes(body)


async def _from_json(request: Request) -> Submission:
    body = await _json_body(request)
    try:
        payload = _loads(body)
    except ValueError as exc:
        raise BadRequest(f"body is not valid JSON ({exc})") from None
    parsed = _validate(PlanRequest, payload)
    return Submission(
        image=_decode_data_uri(parsed.image),
        instructions=parsed.instructions(),
        options=_checked(parsed.options()),
        webhook=parsed.webhook_target(),
    )


def _decode_data_uri(uri: str) -> bytes:
    match = DATA_URI.match(uri)
    if not match:
        raise FieldErrors([{"field": "image", "message": "must be a data URI: data:image/png;base64,..."}])
    # Encoders that wrap lines (GNU base64 without -w0, Python's encodebytes: RFC 2045) or drop the padding are
    # read as they meant; anything else outside the alphabet is named.
    payload = WHITESPACE.sub("", uri[match.end() :])
    payload += "=" * (-len(payload) % 4)
    try:
        return base64.b64decode(payload, validate=True)
    except (binascii.Error, ValueError):
        stray = NOT_BASE64.search(payload)
        why = f"{stray.group()!r} is not a base64 character" if stray else "its length cannot be base64's"
        raise FieldErrors(
            [{"field": "image", "message": f"the data URI's base64 payload is malformed: {why}"}]
        ) from None
