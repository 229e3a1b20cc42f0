"""Bad requests a deployment can try against a running server, each with the answer it must get (status and
the field named), ending with a good step that proves the session they were sent to still works. Used by the
tests and by `scripts/serve_load.py probes`, which prints the table of docs/serve.md."""

from __future__ import annotations

import http.client
import json
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlsplit

import numpy as np

from mgnav.client import encode_npy, encode_png, multipart


@dataclass
class Probe:
    name: str
    method: str
    path: str  # {sid}: the probe session's id
    fields: dict[str, Any] | None = None  # multipart fields (bytes: files)
    body: bytes | None = None  # or a raw body with `content_type`
    content_type: str | None = None
    status: int = 422
    field: str | None = None
    token: str | None = "ok"  # "ok": the server's token; None: no token; other: that token
    headers: dict[str, str] | None = None


@dataclass
class ProbeResult:
    probe: Probe
    status: int
    answer: dict

    @property
    def passed(self) -> bool:
        return self.status == self.probe.status and self.answer.get("field") == self.probe.field


def _frames(width: int, height: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 255, (height, width, 3), dtype=np.uint8)
    depth = np.full((height, width, 1), 2.0, np.float32)
    return rgb, depth


def probes(width: int, height: int, gt_segmenter: bool, token_set: bool, max_body: int) -> list[Probe]:
    rgb, depth = _frames(width, height)
    png, npy = encode_png(rgb), encode_npy(depth)
    ids = encode_npy(np.full((height, width), -1, np.int32))
    good = {"rgb": png, "depth": npy, "gps": "0,0", "compass": "0", "instance": ids if gt_segmenter else None}
    goal = {"goal": png, "goal_instance": ids if gt_segmenter else None}
    step = "/sessions/{sid}/step"

    def with_(**changes):
        out = dict(good)
        out.update(changes)
        return out

    def goal_with(**changes):
        out = dict(goal)
        out.update(changes)
        return out

    bad = [
        Probe("step on an unknown session", "POST", "/sessions/nope/step", good, status=404, field="session_id"),
        Probe("no rgb", "POST", step, with_(rgb=None), field="rgb"),
        Probe("no depth", "POST", step, with_(depth=None), field="depth"),
        Probe("no odometry", "POST", step, with_(gps=None, compass=None), field="gps"),
        Probe("gps with one number", "POST", step, with_(gps="1.0"), field="gps"),
        Probe("compass not a number", "POST", step, with_(compass="north"), field="compass"),
        Probe("gps NaN", "POST", step, with_(gps="nan,0"), field="gps"),
        Probe("both pose and gps", "POST", step, with_(pose="0,0,0"), field="pose"),
        Probe("rgb corrupt bytes", "POST", step, with_(rgb=b"\x89PNG\r\n\x1a\nnot really"), field="rgb"),
        Probe("rgb of the wrong size", "POST", step, with_(rgb=encode_png(np.zeros((height, 2 * width, 3), np.uint8))),
              field="rgb"),
        Probe("rgb grey (one channel)", "POST", step, with_(rgb=encode_png(np.zeros((height, width), np.uint8))),
              field="rgb"),
        Probe("rgb 16-bit", "POST", step, with_(rgb=encode_png(np.zeros((height, width, 3), np.uint16))), field="rgb"),
        Probe("depth as an 8-bit PNG", "POST", step,
              with_(depth=encode_png(np.full((height, width), 20, np.uint8))), field="depth"),
        Probe("depth normalised to [0, 1]", "POST", step,
              with_(depth=encode_npy(np.full((height, width), 0.2, np.float32))), field="depth"),
        Probe("depth .npy in millimetres", "POST", step,
              with_(depth=encode_npy(np.full((height, width), 2000.0, np.float32))), field="depth"),
        Probe("depth of the wrong size", "POST", step,
              with_(depth=encode_npy(np.full((height // 2, width), 2.0, np.float32))), field="depth"),
        Probe("depth with NaN", "POST", step, with_(depth=encode_npy(np.full((height, width), np.nan, np.float32))),
              field="depth"),
        Probe("depth negative", "POST", step, with_(depth=encode_npy(np.full((height, width), -1.0, np.float32))),
              field="depth"),
        Probe("depth .npy of integers", "POST", step, with_(depth=encode_npy(np.full((height, width), 2, np.int32))),
              field="depth"),
        Probe("depth .npy truncated", "POST", step, with_(depth=npy[:40]), field="depth"),
        Probe("depth with two channels", "POST", step,
              with_(depth=encode_npy(np.full((height, width, 2), 2.0, np.float32))), field="depth"),
        Probe("request_id over 128 characters", "POST", step, with_(request_id="x" * 200), field="request_id"),
        Probe("JSON instead of multipart", "POST", step, body=b'{"gps": [0, 0]}', content_type="application/json",
              field="rgb"),
        Probe("multipart body cut short", "POST", step, body=b"--b\r\nContent-Disposition: form-data; name=",
              content_type="multipart/form-data; boundary=b", field="rgb"),
        Probe("multipart without a boundary", "POST", step, body=b"rgb=1", content_type="multipart/form-data",
              status=400, field="body"),
        Probe("body over the size limit", "POST", step, with_(rgb=b"\0" * (max_body + 1)), status=413, field="body"),
        Probe("session without a goal image", "POST", "/sessions", goal_with(goal=None), field="goal"),
        Probe("session on an unknown memory", "POST", "/sessions", goal_with(memory="elsewhere"), status=404,
              field="memory"),
        Probe("session of an unknown task", "POST", "/sessions", goal_with(task="objectnav"), field="task"),
        Probe("session with an unknown goal placement", "POST", "/sessions", goal_with(goal_placement="teleport"),
              field="goal_placement"),
        Probe("session with a corrupt goal image", "POST", "/sessions", goal_with(goal=b"GIF89a..."), field="goal"),
        Probe("session with a goal image of the wrong size", "POST", "/sessions",
              goal_with(goal=encode_png(np.zeros((height + 1, width, 3), np.uint8))), field="goal"),
        Probe("start_pose with two numbers", "POST", "/sessions", goal_with(start_pose="1,2"), field="start_pose"),
        Probe("unknown depth unit", "POST", "/sessions", goal_with(depth_unit="feet"), field="depth_unit"),
        Probe("state of an unknown session", "GET", "/sessions/nope", status=404, field="session_id"),
        Probe("delete an unknown session", "DELETE", "/sessions/nope", status=404, field="session_id"),
        Probe("unknown path", "GET", "/nowhere", status=404, field=None),
        Probe("wrong method", "PUT", "/sessions", status=405, field=None),
    ]
    if gt_segmenter:
        bad += [Probe("no instance buffer (ground-truth segmenter)", "POST", step, with_(instance=None),
                      field="instance"),
                Probe("instance buffer of floats", "POST", step,
                      with_(instance=encode_npy(np.zeros((height, width), np.float32))), field="instance")]
    if token_set:
        bad += [Probe("no token", "GET", "/health", token=None, status=401, field="token"),
                Probe("wrong token", "POST", step, good, token="not-the-token", status=401, field="token"),
                Probe("no token on the live page", "GET", "/", token=None, status=401, field="token")]
    bad.append(Probe("a good step after all of these", "POST", step, good, status=200, field=None))
    return bad


def send(url: str, probe: Probe, sid: str, token: str | None, timeout: float = 60.0) -> ProbeResult:
    parts = urlsplit(url)
    conn = http.client.HTTPConnection(parts.hostname, parts.port, timeout=timeout)
    headers = dict(probe.headers or {})
    body = probe.body
    if probe.fields is not None:
        body, headers["Content-Type"] = multipart(probe.fields)
    elif probe.content_type:
        headers["Content-Type"] = probe.content_type
    auth = token if probe.token == "ok" else probe.token
    if auth:
        headers["Authorization"] = f"Bearer {auth}"
    try:
        conn.request(probe.method, probe.path.format(sid=sid), body=body, headers=headers)
        response = conn.getresponse()
        data = response.read()
    finally:
        conn.close()
    try:
        answer = json.loads(data)
    except ValueError:
        answer = {"raw": data[:200].decode("utf-8", "replace")}
    return ProbeResult(probe, response.status, answer if isinstance(answer, dict) else {"raw": answer})


def run_probes(url: str, token: str | None = None) -> list[ProbeResult]:
    """Opens a probe session, sends every probe, closes the session."""
    from mgnav.client import NavClient

    client = NavClient(url, token=token)
    health = client.health()
    frame = health["expected_frame"]
    gt = any(str(m.get("segmenter", "")).startswith("gt-") for m in health["memories"].values())
    width, height = frame["width"], frame["height"]
    rgb, _ = _frames(width, height)
    ids = np.full((height, width), -1, np.int32) if gt else None
    sid = client.create_session(rgb, goal_instance=ids)["session_id"]
    try:
        return [send(url, p, sid, token) for p in probes(width, height, gt, token is not None, health["max_body_bytes"])]
    finally:
        client.delete(sid)
        client.close()
