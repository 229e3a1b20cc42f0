"""Sessions: one robot's episode each, with its agent, a lock that serialises its steps, what the live view
shows, and the bookkeeping that keeps the server bounded (a cap on sessions and steps, an idle timeout)."""

from __future__ import annotations

import asyncio
import secrets
import time
from dataclasses import dataclass, field
from typing import Any

from mgnav.serve.errors import SessionError


@dataclass
class Session:
    id: str
    memory: Any  # LoadedMemory
    agent: Any
    task: str
    goal_placement: str
    goal_png: bytes
    depth_unit: str
    created: float = field(default_factory=time.monotonic)
    last_used: float = field(default_factory=time.monotonic)
    steps: int = 0
    stopped: bool = False
    seen_far: bool = False  # a depth reading beyond 1 m has arrived (see decode.decode_depth)
    lock: asyncio.Lock = field(default_factory=asyncio.Lock)
    frame: bytes = b""  # the last RGB upload as sent (PNG or JPEG), for the live view
    frame_type: str = "image/png"
    last: dict = field(default_factory=dict)  # the last step's answer
    version: int = 0  # bumped on every change the live view shows

    def touch(self) -> None:
        self.last_used = time.monotonic()


class SessionStore:
    """Bounded set of sessions; `changed` wakes the live views' event streams."""

    def __init__(self, max_sessions: int, idle_timeout: float) -> None:
        self.max_sessions, self.idle_timeout = int(max_sessions), float(idle_timeout)
        self._sessions: dict[str, Session] = {}
        self.version = 0
        self._changed = asyncio.Event()
        self.latest: str | None = None  # the newest session (what `/` follows)

    def __len__(self) -> int:
        return len(self._sessions)

    def ids(self) -> list[str]:
        return list(self._sessions)

    def ensure_room(self) -> None:
        """Raises (429) when the store is full after dropping expired sessions."""
        self.expire()
        if len(self._sessions) >= self.max_sessions:
            raise SessionError(f"{len(self._sessions)} sessions are open, the server's limit is {self.max_sessions}; "
                               f"DELETE a finished one, or wait: sessions idle for {self.idle_timeout:g} s are dropped",
                               status=429, field=None)

    def add(self, make) -> Session:
        """`make(id) -> Session`, called only when there is room."""
        self.ensure_room()
        sid = secrets.token_urlsafe(9)
        session = make(sid)
        self._sessions[sid] = session
        self.latest = sid
        self.notify()
        return session

    def get(self, sid: str) -> Session:
        session = self._sessions.get(sid)
        if session is None:
            raise SessionError(f"no session {sid!r}: it was never created, was deleted, or was dropped after "
                               f"{self.idle_timeout:g} s idle; POST /sessions to start one")
        return session

    def remove(self, sid: str) -> Session:
        session = self.get(sid)
        del self._sessions[sid]
        if self.latest == sid:
            self.latest = next(reversed(self._sessions), None)
        self.notify()
        return session

    def expire(self) -> list[str]:
        """Drops sessions idle past the timeout (a session whose step is running is never idle)."""
        now = time.monotonic()
        old = [sid for sid, s in self._sessions.items()
               if now - s.last_used > self.idle_timeout and not s.lock.locked()]
        for sid in old:
            self.remove(sid)
        return old

    def notify(self, session: Session | None = None) -> None:
        if session is not None:
            session.version += 1
        self.version += 1
        self._changed.set()
        self._changed = asyncio.Event()

    async def wait_change(self, version: int, timeout: float) -> int:
        """Returns the store's version once it differs from `version`, or after `timeout` seconds."""
        if self.version == version:
            event = self._changed
            try:
                await asyncio.wait_for(event.wait(), timeout)
            except asyncio.TimeoutError:
                pass
        return self.version
