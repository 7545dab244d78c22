"""Artifact downloads from any store (shared.store.Store): Starlette's FileResponse (Range, ETag, Last-Modified)
over the store's streamed reads, with its range errors as problem details instead of text/plain, and 304 Not
Modified for an If-None-Match that holds the artifact's ETag. A store that hands out its own download URLs (S3 with
`LVP_S3_PRESIGN=true`) is answered with a redirect to one instead."""

import os
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import IO

import anyio.to_thread
from starlette.datastructures import Headers
from starlette.responses import (
    FileResponse,
    MalformedRangeHeader,
    RangeNotSatisfiable,
    RedirectResponse,
    Response,
)
from starlette.types import Receive, Scope, Send

from services.gateway.head import HEAD_KEY
from services.gateway.problems import problem_response
from shared.schemas.common import Problem
from shared.store import ArtifactStat, Store

VALIDATORS = ("etag", "last-modified", "cache-control")
"""Headers a 304 repeats from the 200 it stands for."""
PATHSEND = "http.response.pathsend"


def etag_matches(if_none_match: str, etag: str) -> bool:
    """The weak comparison of RFC 9110 13.1.2: `*`, or any listed tag equal to `etag` once `W/` is dropped."""
    tags = {tag.strip().removeprefix("W/") for tag in if_none_match.split(",")}
    return "*" in tags or etag.removeprefix("W/") in tags


def artifact_response(store: Store, plan_id: str, name: str, media_type: str, filename: str | None = None) -> Response:
    """The download of artifact `name`: a redirect to the store's own URL for it, else the bytes through here."""
    if (url := store.download_url(plan_id, name)) is not None:
        return RedirectResponse(url, status_code=307)
    return ArtifactResponse(store, plan_id, name, media_type, filename)


def _stat_result(stat: ArtifactStat) -> os.stat_result:
    return os.stat_result((0o100644, 0, 0, 1, 0, 0, stat.size, int(stat.modified), stat.modified, stat.modified))


class _StoreFile:
    """The async file FileResponse reads: a stream of the artifact from the last offset sought."""

    def __init__(self, store: Store, plan_id: str, name: str) -> None:
        self.store, self.plan_id, self.name = store, plan_id, name
        self.offset = 0
        self.stream: IO[bytes] | None = None

    async def seek(self, offset: int) -> None:
        await self.aclose()
        self.offset = offset

    async def read(self, size: int) -> bytes:
        """Exactly `size` bytes, fewer only at the end (FileResponse takes a short chunk for the last)."""
        if self.stream is None:
            self.stream = await anyio.to_thread.run_sync(self.store.read_from, self.plan_id, self.name, self.offset)
        chunks: list[bytes] = []
        wanted = size
        while wanted > 0 and (chunk := await anyio.to_thread.run_sync(self.stream.read, wanted)):
            chunks.append(chunk)
            wanted -= len(chunk)
        data = b"".join(chunks)
        self.offset += len(data)
        return data

    async def aclose(self) -> None:
        if self.stream is not None:
            stream, self.stream = self.stream, None
            await anyio.to_thread.run_sync(stream.close)


class ArtifactResponse(FileResponse):
    def __init__(self, store: Store, plan_id: str, name: str, media_type: str, filename: str | None = None) -> None:
        self.store, self.plan_id = store, plan_id
        stat = store.stat(plan_id, name)
        super().__init__(name, media_type=media_type, filename=filename, stat_result=_stat_result(stat))
        if stat.etag is not None:
            self.headers["etag"] = stat.etag

    @asynccontextmanager
    async def _open_file(self) -> AsyncIterator[tuple[_StoreFile, os.stat_result]]:  # type: ignore[override]
        # Starlette's own opens self.path; this one streams from the store (the pinned Starlette's signature).
        assert self.stat_result is not None
        file = _StoreFile(self.store, self.plan_id, str(self.path))
        try:
            yield file, self.stat_result
        finally:
            with anyio.CancelScope(shield=True):
                await file.aclose()

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope.get(HEAD_KEY):
            scope = {**scope, "method": "HEAD"}
        # The bytes come from the store, never from a path the server could send itself.
        scope = {**scope, "extensions": {k: v for k, v in scope.get("extensions", {}).items() if k != PATHSEND}}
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
