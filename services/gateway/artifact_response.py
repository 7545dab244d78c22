"""Artifact downloads: Starlette's FileResponse (Range, ETag, Last-Modified), with its range errors as problem
details instead of text/plain, and 304 Not Modified for an If-None-Match that holds the file's ETag."""

import os
from pathlib import Path

from starlette.datastructures import Headers
from starlette.responses import FileResponse, MalformedRangeHeader, RangeNotSatisfiable, Response
from starlette.types import Receive, Scope, Send

from services.gateway.head import HEAD_KEY
from services.gateway.problems import problem_response
from shared.schemas.common import Problem

VALIDATORS = ("etag", "last-modified", "cache-control")
"""Headers a 304 repeats from the 200 it stands for."""


def etag_matches(if_none_match: str, etag: str) -> bool:
    """The weak comparison of RFC 9110 13.1.2: `*`, or any listed tag equal to `etag` once `W/` is dropped."""
    tags = {tag.strip().removeprefix("W/") for tag in if_none_match.split(",")}
    return "*" in tags or etag.removeprefix("W/") in tags


class ArtifactResponse(FileResponse):
    def __init__(self, path: Path, media_type: str) -> None:
        super().__init__(path, media_type=media_type, stat_result=os.stat(path))

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope.get(HEAD_KEY):
            scope = {**scope, "method": "HEAD"}
        request = Headers(scope=scope)
        if (if_none_match := request.get("if-none-match")) is not None and etag_matches(
            if_none_match, self.headers["etag"]
        ):
            kept = {name: self.headers[name] for name in VALIDATORS if name in self.headers}
            await Response(status_code=304, headers=kept)(scope, receive, send)
            return
        if (ranges := request.get("range")) is not None and request.get("if-range") is None:
            assert self.stat_result is not None
            try:
                self._parse_range_header(ranges, self.stat_result.st_size)
            except MalformedRangeHeader as exc:
                await self._problem(400, "Bad request", f"Range {ranges!r}: {exc.content}", scope, receive, send)
                return
            except RangeNotSatisfiable as exc:
                await self._problem(
                    416,
                    "Range not satisfiable",
                    f"Range {ranges!r} is beyond the {exc.max_size}-byte file",
                    scope,
                    receive,
                    send,
                    exc.max_size,
                )
                return
        await super().__call__(scope, receive, send)

    @staticmethod
    async def _problem(
        status: int, title: str, detail: str, scope: Scope, receive: Receive, send: Send, size: int | None = None
    ) -> None:
        headers = {"Content-Range": f"bytes */{size}"} if size is not None else None
        problem = Problem(type="/problems/bad-range", title=title, status=status, detail=detail, instance=scope["path"])
        await problem_response(problem, headers)(scope, receive, send)
