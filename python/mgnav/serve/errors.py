"""Errors the server answers with a 4xx JSON body naming the request field at fault."""

from __future__ import annotations

from mgnav.errors import InvalidInputError, MGNavError


class FieldError(InvalidInputError):
    """A request field is missing or malformed; `status` is the HTTP status to answer with (422 by default)."""

    def __init__(self, field: str, message: str, status: int = 422) -> None:
        super().__init__(f"{field}: {message}")
        self.field, self.message, self.status = field, message, status


class SessionError(MGNavError):
    """An unknown, expired or failed session, or no room for a new one (`status`: 404, 409 or 429)."""

    def __init__(self, message: str, status: int = 404, field: str | None = "session_id") -> None:
        super().__init__(message)
        self.message, self.status, self.field = message, status, field


def error_body(status: int, field: str | None, message: str) -> dict:
    kind = {400: "bad_request", 401: "unauthorized", 404: "not_found", 405: "method_not_allowed",
            409: "conflict", 413: "too_large", 415: "unsupported_media_type", 422: "invalid_field",
            429: "too_many_sessions"}.get(status, "error")
    return {"error": kind, "field": field, "detail": message}
