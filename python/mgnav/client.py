"""A small client of `mgnav serve` (standard library only: one persistent HTTP/1.1 connection per client).

    client = NavClient("http://127.0.0.1:8000", token=None)
    robot = client.agent(task="imagenav")     # MGNavAgent's interface, over HTTP
    robot.reset(goal_rgb)
    action = robot.act({"rgb": rgb, "depth": depth, "gps": gps, "compass": compass})
    robot.close()

`NavClient` itself maps the API one call per endpoint. Arrays are sent losslessly: RGB as PNG, depth as float32
.npy in metres (or a 16-bit PNG in millimetres with `depth_format="png"`). One client per thread."""

from __future__ import annotations

import http.client
import io
import json
import secrets
import threading
from typing import Any
from urllib.parse import urlsplit

import numpy as np

from mgnav.errors import InvalidInputError, MGNavError


class ServerError(MGNavError):
    """The server answered an error: `status` (HTTP), `field` (the request field at fault, or None), `detail`."""

    def __init__(self, status: int, field: str | None, detail: str) -> None:
        super().__init__(f"HTTP {status}" + (f" ({field})" if field else "") + f": {detail}")
        self.status, self.field, self.detail = status, field, detail


def encode_png(image: np.ndarray) -> bytes:
    import cv2

    arr = np.asarray(image)
    if arr.ndim == 3 and arr.shape[2] == 3:
        arr = cv2.cvtColor(np.ascontiguousarray(arr), cv2.COLOR_RGB2BGR)
    ok, data = cv2.imencode(".png", np.ascontiguousarray(arr))
    if not ok:
        raise InvalidInputError(f"could not encode an array of {arr.dtype} {arr.shape} as PNG")
    return data.tobytes()


def encode_npy(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(array), allow_pickle=False)
    return buf.getvalue()


def encode_depth(depth: np.ndarray, depth_format: str = "npy") -> bytes:
    """float metres -> float32 .npy, or a 16-bit PNG in millimetres (`depth_format="png"`)."""
    d = np.asarray(depth, dtype=np.float32)
    if depth_format == "npy":
        return encode_npy(d)
    if depth_format == "png":
        return encode_png(np.clip(np.round(d.reshape(d.shape[0], d.shape[1]) * 1000.0), 0, 65535).astype(np.uint16))
    raise InvalidInputError(f"depth_format {depth_format!r}: expected npy or png")


def _numbers(values) -> str:
    return ",".join(repr(float(v)) for v in np.asarray(values, dtype=np.float64).reshape(-1))


def multipart(fields: dict[str, Any]) -> tuple[bytes, str]:
    """(body, content type) of a multipart/form-data request: bytes values are files, the rest text."""
    boundary = "mgnav" + secrets.token_hex(12)
    out = io.BytesIO()
    for name, value in fields.items():
        if value is None:
            continue
        out.write(f"--{boundary}\r\n".encode())
        if isinstance(value, (bytes, bytearray)):
            out.write(f'Content-Disposition: form-data; name="{name}"; filename="{name}"\r\n'
                      "Content-Type: application/octet-stream\r\n\r\n".encode())
            out.write(bytes(value))
        else:
            out.write(f'Content-Disposition: form-data; name="{name}"\r\n\r\n'.encode())
            out.write(str(value).encode())
        out.write(b"\r\n")
    out.write(f"--{boundary}--\r\n".encode())
    return out.getvalue(), f"multipart/form-data; boundary={boundary}"


class NavClient:
    def __init__(self, url: str = "http://127.0.0.1:8000", token: str | None = None, timeout: float = 120.0) -> None:
        parts = urlsplit(url)
        if parts.scheme not in ("http", "https") or not parts.hostname:
            raise InvalidInputError(f"url {url!r}: expected http://HOST:PORT")
        self.url, self.token, self.timeout = url.rstrip("/"), token, float(timeout)
        self._parts = parts
        self._conn: http.client.HTTPConnection | None = None
        self._lock = threading.Lock()

    # ---- transport --------------------------------------------------------------------------------------------
    def _connection(self) -> http.client.HTTPConnection:
        if self._conn is None:
            cls = http.client.HTTPSConnection if self._parts.scheme == "https" else http.client.HTTPConnection
            self._conn = cls(self._parts.hostname, self._parts.port, timeout=self.timeout)
        return self._conn

    def request(self, method: str, path: str, fields: dict[str, Any] | None = None) -> Any:
        """One request; JSON answers are decoded, errors raise `ServerError`. Retries once on a dropped
        keep-alive connection (never after the server has answered)."""
        body, headers = None, {}
        if fields is not None:
            body, headers["Content-Type"] = multipart(fields)
        if self.token:
            headers["Authorization"] = f"Bearer {self.token}"
        with self._lock:
            for attempt in (0, 1):
                conn = self._connection()
                try:
                    conn.request(method, path, body=body, headers=headers)
                    response = conn.getresponse()
                    data = response.read()
                    break
                except (ConnectionError, http.client.BadStatusLine, http.client.CannotSendRequest) as exc:
                    conn.close()
                    self._conn = None
                    if attempt:
                        raise MGNavError(f"{method} {self.url}{path}: {exc}") from None
        kind = response.getheader("content-type", "")
        if response.status >= 400:
            try:
                err = json.loads(data)
            except ValueError:
                err = {"field": None, "detail": data[:200].decode("utf-8", "replace")}
            raise ServerError(response.status, err.get("field"), str(err.get("detail")))
        return json.loads(data) if kind.startswith("application/json") else data

    def close(self) -> None:
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    def __enter__(self) -> NavClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- the API ----------------------------------------------------------------------------------------------
    def health(self) -> dict:
        return self.request("GET", "/health")

    def create_session(self, goal_rgb, memory: str | None = None, task: str = "imagenav",
                       goal_placement: str = "auto", goal_instance=None, start_pose=None,
                       depth_unit: str | None = None) -> dict:
        fields = {"goal": goal_rgb if isinstance(goal_rgb, bytes) else encode_png(goal_rgb), "memory": memory,
                  "task": task, "goal_placement": goal_placement,
                  "goal_instance": None if goal_instance is None else encode_npy(np.asarray(goal_instance, np.int32)),
                  "start_pose": None if start_pose is None else _numbers(start_pose), "depth_unit": depth_unit}
        return self.request("POST", "/sessions", fields)

    def step(self, session_id: str, rgb, depth, gps=None, compass=None, pose=None, instance=None,
             request_id: str | None = None, depth_format: str = "npy") -> dict:
        fields = {"rgb": rgb if isinstance(rgb, bytes) else encode_png(rgb),
                  "depth": depth if isinstance(depth, bytes) else encode_depth(depth, depth_format),
                  "gps": None if gps is None else _numbers(gps),
                  "compass": None if compass is None else _numbers(compass),
                  "pose": None if pose is None else _numbers(pose),
                  "instance": instance if instance is None or isinstance(instance, bytes)
                  else encode_npy(np.asarray(instance, np.int32)),
                  "request_id": request_id}
        return self.request("POST", f"/sessions/{session_id}/step", fields)

    def state(self, session_id: str) -> dict:
        return self.request("GET", f"/sessions/{session_id}")

    def sessions(self) -> dict:
        return self.request("GET", "/sessions")

    def delete(self, session_id: str) -> dict:
        return self.request("DELETE", f"/sessions/{session_id}")

    def agent(self, **session_options) -> RemoteAgent:
        return RemoteAgent(self, **session_options)


class RemoteAgent:
    """`MGNavAgent`'s `reset(goal_image, goal_instances=None, start_pose=None)` / `act(observation) -> action`
    over HTTP, one server session per episode. `send_instances` passes the built-in world's instance buffers
    on (for a memory served with the ground-truth segmenter)."""

    def __init__(self, client: NavClient, memory: str | None = None, task: str = "imagenav",
                 goal_placement: str = "auto", send_instances: bool = True, depth_format: str = "npy") -> None:
        self.client, self.memory, self.task, self.goal_placement = client, memory, task, goal_placement
        self.send_instances, self.depth_format = send_instances, depth_format
        self.session_id: str | None = None
        self.last: dict = {}

    def reset(self, goal_image, goal_instances=None, start_pose=None) -> None:
        self.close()
        answer = self.client.create_session(goal_image, memory=self.memory, task=self.task,
                                            goal_placement=self.goal_placement,
                                            goal_instance=goal_instances if self.send_instances else None,
                                            start_pose=start_pose)
        self.session_id, self.last = answer["session_id"], answer

    def act(self, observation: dict[str, Any]) -> int:
        if self.session_id is None:
            raise InvalidInputError("call reset(goal_image) before act()")
        self.last = self.client.step(self.session_id, observation["rgb"], observation["depth"],
                                     gps=observation["gps"], compass=observation["compass"],
                                     instance=observation.get("instance") if self.send_instances else None,
                                     depth_format=self.depth_format)
        return int(self.last["action"])

    @property
    def state(self) -> dict:
        return self.last.get("state", {})

    def close(self) -> None:
        if self.session_id is not None:
            try:
                self.client.delete(self.session_id)
            except ServerError as exc:
                if exc.status != 404:  # (already dropped: idle timeout)
                    raise
            self.session_id = None
