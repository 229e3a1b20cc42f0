"""ASGI guards in front of every route (the OpenAPI description and the live page included): the token, and
the body size limit, checked on the declared length and on the bytes actually received."""

from __future__ import annotations

import hmac
import json
from urllib.parse import parse_qs

from starlette.exceptions import HTTPException

from mgnav.serve.errors import error_body


async def _send_json(send, status: int, body: dict, headers: list | None = None) -> None:
    data = json.dumps(body).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(data)).encode()),
                            *(headers or [])]})
    await send({"type": "http.response.body", "body": data})


def request_token(scope) -> str | None:
    for key, value in scope.get("headers", []):
        if key == b"authorization":
            text = value.decode("latin-1")
            return text[7:] if text.lower().startswith("bearer ") else text
    query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
    return query.get("token", [None])[0]


class TokenGuard:
    def __init__(self, app, token: str | None) -> None:
        self.app, self.token = app, token

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or self.token is None:
            return await self.app(scope, receive, send)
        given = request_token(scope)
        if given is None or not hmac.compare_digest(given.encode(), self.token.encode()):
            what = "missing" if given is None else "wrong"
            return await _send_json(send, 401, error_body(401, "token", f"{what} token; send the header "
                                    "'Authorization: Bearer TOKEN' (or ?token=TOKEN for the live page)"),
                                    [(b"www-authenticate", b"Bearer")])
        return await self.app(scope, receive, send)


class BodyTooLarge(HTTPException):
    """Raised from `receive` once more bytes than the limit arrived (a body without a declared length). An
    HTTPException, so the framework's body parsing passes it on instead of calling it a parse error."""

    def __init__(self, detail: str) -> None:
        super().__init__(status_code=413, detail=detail)


class BodyLimit:
    def __init__(self, app, limit: int) -> None:
        self.app, self.limit = app, int(limit)

    def _message(self, size: str) -> dict:
        return error_body(413, "body", f"request body of {size} bytes is over the server's limit of {self.limit} "
                                       "bytes (--max-body-bytes); send smaller images")

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        for key, value in scope.get("headers", []):
            if key == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    return await _send_json(send, 400, error_body(400, "content-length", f"{value!r} is not a number"))
                if declared > self.limit:
                    return await _send_json(send, 413, self._message(str(declared)))
        received = 0
        started = False

        async def counted():
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.limit:
                    raise BodyTooLarge(self._message(f"more than {self.limit}")["detail"])
            return message

        async def tracked(message):
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, counted, tracked)
        except BodyTooLarge:
            if not started:
                await _send_json(send, 413, self._message(f"more than {self.limit}"))
