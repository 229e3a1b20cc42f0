"""The HTTP API (FastAPI on uvicorn): sessions, steps, state, the live view's data and event streams.

The agent is CPU-heavy and not thread-safe: each session's steps run one at a time (an asyncio lock per session)
in a small thread pool, so the event loop keeps answering other sessions, health checks and the live view while
an agent thinks. A failing step answers a 4xx naming the field; an agent that raises mid-step has an unknown
state, so its session is closed (409) and no other session is touched."""

from __future__ import annotations

import asyncio
import dataclasses
import json
import time
from concurrent.futures import ThreadPoolExecutor
from contextlib import asynccontextmanager
from typing import Any

import numpy as np
from fastapi import FastAPI, File, Form, Request, UploadFile
from fastapi.exceptions import RequestValidationError
from fastapi.responses import HTMLResponse, JSONResponse, Response, StreamingResponse
from pydantic import BaseModel, Field
from starlette.exceptions import HTTPException

from mgnav.errors import InvalidInputError, MGNavError
from mgnav.serve import decode
from mgnav.serve.agents import AgentFactory, LoadedMemory
from mgnav.serve.camera import agent_embodiment, expected_frame
from mgnav.serve.config import ServeConfig
from mgnav.serve.errors import FieldError, SessionError, error_body
from mgnav.serve.guards import BodyLimit, TokenGuard
from mgnav.serve.sessions import Session, SessionStore
from mgnav.serve.state import ACTION_NAMES, agent_state, agent_trajectory, agent_waypoints

KEEPALIVE_S = 5.0  # seconds between comments on an idle event stream (also how soon a stream sees shutdown)
MAP_POINTS = 4000  # scan-map points sent to the live view at most


class ErrorAnswer(BaseModel):
    error: str
    field: str | None = Field(description="the request field at fault, when one is")
    detail: str


class SessionAnswer(BaseModel):
    session_id: str
    memory: str
    task: str
    goal_placement: str = Field(description="how the last leg ends (auto resolved for the task)")
    expected_frame: dict[str, Any] = Field(description="the RGB / depth frames each step must send")
    state: dict[str, Any]
    view: str = Field(description="path of the session's live page")


class StepAnswer(BaseModel):
    session_id: str
    step: int = Field(description="1 for the first step of the session")
    request_id: str | None = Field(description="echo of the request's request_id")
    action: int = Field(description="0 stop, 1 move_forward (0.25 m), 2 turn_left, 3 turn_right (30 degrees)")
    action_name: str
    stop: bool
    waypoints: list[list[float]] = Field(description="the local policy's trajectory, robot frame (forward, left) m")
    state: dict[str, Any]
    timing_ms: dict[str, float]


class StateAnswer(BaseModel):
    session_id: str
    memory: str
    task: str
    goal_placement: str
    steps: int
    stopped: bool
    idle_s: float
    state: dict[str, Any]
    last: dict[str, Any]


def _json_error(status: int, field: str | None, message: str) -> JSONResponse:
    return JSONResponse(error_body(status, field, message), status_code=status)


async def _read(upload: UploadFile | None) -> bytes | None:
    if upload is None:
        return None
    return await upload.read()


def create_app(config: ServeConfig, factory: AgentFactory | None = None):
    """The ASGI app to serve (the FastAPI app behind the token and body-size guards, as `.fastapi`).
    `factory` (models and memories) is built from `config.models` when not given; the memories of
    `config.memories` are loaded here, once."""
    factory = factory or AgentFactory(config.models)
    frame = expected_frame(factory.policy, config.embodiment)
    robot = agent_embodiment(config.embodiment)  # what each session's agent runs as
    memories: dict[str, LoadedMemory] = {}
    for folder in config.memories:
        loaded = factory.load_memory(folder)
        if loaded.name in memories:
            raise MGNavError(f"two memories named {loaded.name!r}; give each folder its own name")
        memories[loaded.name] = loaded
    executor = ThreadPoolExecutor(max_workers=config.workers, thread_name_prefix="mgnav-agent")
    holder: dict[str, Any] = {}

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        holder["store"] = store = SessionStore(config.max_sessions, config.idle_timeout)
        holder["closing"] = False

        async def reap() -> None:
            while True:
                await asyncio.sleep(min(5.0, config.idle_timeout / 4))
                store.expire()

        task = asyncio.create_task(reap())
        try:
            yield
        finally:
            holder["closing"] = True
            task.cancel()
            executor.shutdown(wait=False, cancel_futures=True)

    app = FastAPI(title="MG-Nav navigation server", version=_version(), lifespan=lifespan, docs_url=None,
                  redoc_url=None, description=__doc__,
                  responses={k: {"model": ErrorAnswer} for k in (401, 404, 409, 413, 422, 429)})

    def store() -> SessionStore:
        return holder["store"]

    # ---- errors: always JSON, always naming the field -----------------------------------------------------
    @app.exception_handler(FieldError)
    async def _field(request: Request, exc: FieldError):
        return _json_error(exc.status, exc.field, str(exc))

    @app.exception_handler(SessionError)
    async def _session(request: Request, exc: SessionError):
        return _json_error(exc.status, exc.field, exc.message)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError):
        errors = exc.errors()
        first = errors[0] if errors else {}
        loc = [str(p) for p in first.get("loc", ()) if p not in ("body", "query", "path", "form")]
        field = loc[-1] if loc else None
        msg = first.get("msg", "invalid request")
        if "multipart" not in request.headers.get("content-type", "") and request.method == "POST":
            msg += "; send multipart/form-data (files rgb, depth, goal; form fields as text)"
        return _json_error(422, field, f"{field}: {msg}" if field else msg)

    @app.exception_handler(HTTPException)
    async def _http(request: Request, exc: HTTPException):
        field = "body" if exc.status_code in (400, 413) else None
        return _json_error(exc.status_code, field, str(exc.detail))

    # ---- the service ----------------------------------------------------------------------------------------
    @app.get("/health", summary="liveness, sessions open, the memories served and the frame expected")
    async def health() -> dict:
        return {"status": "ok", "version": _version(), "sessions": len(store()), "max_sessions": config.max_sessions,
                "idle_timeout_s": config.idle_timeout, "max_body_bytes": config.max_body_bytes,
                "memories": {name: {"nodes": m.memory.graph.num_nodes, "edges": m.memory.graph.num_edges,
                                    "segmenter": getattr(m.segmenter, "name", "none")}
                             for name, m in memories.items()},
                "expected_frame": frame.to_json()}

    @app.post("/sessions", response_model=SessionAnswer, status_code=201,
              summary="start an episode toward a goal image on one memory")
    async def create_session(
        goal: UploadFile = File(description="goal image, PNG or JPEG, the camera's size"),
        memory: str | None = Form(None, description="memory name (folder name); optional with one memory"),
        task: str = Form("imagenav", description="imagenav | instance-imagenav"),
        goal_placement: str = Form("auto", description="auto | depth | local | object | view | none"),
        goal_instance: UploadFile | None = File(None, description="built-in world only: the goal view's instance "
                                                                 "buffer (.npy), for the ground-truth segmenter"),
        start_pose: str | None = Form(None, description="'x,z,yaw' map pose of the start (an oracle; by default "
                                                        "the agent localizes itself)"),
        depth_unit: str | None = Form(None, description="metric | normalised (default: the embodiment's)"),
    ) -> dict:
        if memory is None:
            if len(memories) != 1:
                raise FieldError("memory", f"this server holds {len(memories)} memories; name one of "
                                           f"{', '.join(memories)}")
            memory = next(iter(memories))
        if memory not in memories:
            raise FieldError("memory", f"no memory {memory!r}; this server holds {', '.join(memories)}", status=404)
        loaded = memories[memory]
        unit = depth_unit or frame.depth_unit
        if unit not in ("metric", "normalised"):
            raise FieldError("depth_unit", f"{depth_unit!r} is not metric or normalised")
        session_frame = dataclasses.replace(frame, depth_unit=unit)
        goal_bytes = await _read(goal)
        instance_bytes = await _read(goal_instance)
        pose = decode.parse_floats("start_pose", start_pose, 3)
        store().ensure_room()  # refuse before the (costly) reset

        def prepare():
            rgb = decode.decode_rgb("goal", goal_bytes, session_frame)
            ids = decode.decode_instance("goal_instance", instance_bytes, session_frame)
            _needs_instances(loaded, ids, "goal_instance")
            agent, placement = factory.new_agent(loaded, task, goal_placement, embodiment=robot)
            agent.reset(rgb, goal_instances=ids, start_pose=pose)
            return agent, placement

        agent, placement = await asyncio.get_running_loop().run_in_executor(executor, _guard(prepare, "goal"))
        session = store().add(lambda sid: Session(sid, loaded, agent, task, placement, goal_bytes, unit))
        session.frame_type = _image_type(goal_bytes)
        return {"session_id": session.id, "memory": memory, "task": task, "goal_placement": placement,
                "expected_frame": session_frame.to_json(), "state": agent_state(agent),
                "view": f"/sessions/{session.id}/view"}

    @app.get("/sessions", summary="the open sessions")
    async def list_sessions() -> dict:
        now = time.monotonic()
        return {"latest": store().latest,
                "sessions": [{"session_id": s.id, "memory": s.memory.name, "task": s.task, "steps": s.steps,
                              "stopped": s.stopped, "idle_s": round(now - s.last_used, 1)}
                             for s in (store().get(i) for i in store().ids())]}

    # The answer is serialised directly (its shape is documented by StepAnswer): validating it again costs
    # a share of the few milliseconds the server may add to a step.
    @app.post("/sessions/{session_id}/step", response_model=None, responses={200: {"model": StepAnswer}},
              summary="one observation in, one action (and the agent's belief) out")
    async def step(
        session_id: str,
        rgb: UploadFile = File(description="RGB frame, PNG or JPEG"),
        depth: UploadFile = File(description="depth: 16-bit PNG in millimetres, or float32 .npy in metres"),
        gps: str | None = Form(None, description="Habitat GPS 'forward,right' metres from the start"),
        compass: str | None = Form(None, description="Habitat compass, radians counter-clockwise from the start"),
        pose: str | None = Form(None, description="or odometry 'x,y,yaw' (forward, left, radians) from the start"),
        instance: UploadFile | None = File(None, description="built-in world only: instance buffer (.npy)"),
        request_id: str | None = Form(None, max_length=128, description="echoed in the answer"),
    ) -> Response:
        t_start = time.perf_counter()
        session = store().get(session_id)
        session.touch()
        rgb_bytes, depth_bytes, instance_bytes = await _read(rgb), await _read(depth), await _read(instance)
        odom = decode.odometry(gps, compass, pose)
        async with session.lock:
            session = store().get(session_id)  # (it may have been closed while this request waited)
            if session.stopped:
                raise SessionError(f"session {session_id} ended: the agent called stop at step {session.steps}; "
                                   "DELETE it and POST /sessions for a new episode", status=409)
            if session.steps >= config.max_steps:
                raise SessionError(f"session {session_id} has run {session.steps} steps, the server's limit "
                                   "(--max-steps); DELETE it and start a new one", status=409)
            session_frame = dataclasses.replace(frame, depth_unit=session.depth_unit)

            def run():
                t0 = time.perf_counter()
                obs = {"rgb": decode.decode_rgb("rgb", rgb_bytes, session_frame),
                       "depth": decode.decode_depth("depth", depth_bytes, session_frame, session.seen_far), **odom}
                ids = decode.decode_instance("instance", instance_bytes, session_frame)
                _needs_instances(session.memory, ids, "instance")
                if ids is not None:
                    obs["instance"] = ids
                t1 = time.perf_counter()
                try:
                    action = int(session.agent.act(obs))
                    t2 = time.perf_counter()
                    state, waypoints = agent_state(session.agent), agent_waypoints(session.agent)
                except Exception as exc:  # the agent's state is unknown now: this session cannot go on
                    raise _AgentFailed(exc) from exc
                far = bool(float(obs["depth"].max()) > 1.0)
                return action, far, state, waypoints, t1 - t0, t2 - t1

            try:
                action, far, state, waypoints, t_decode, t_agent = await asyncio.get_running_loop().run_in_executor(
                    executor, run)
            except _AgentFailed as failed:
                store().remove(session_id)
                exc = failed.cause
                raise SessionError(f"the agent of session {session_id} failed on step {session.steps + 1} "
                                   f"({type(exc).__name__}: {exc}); the session is closed, start a new one",
                                   status=409, field=None) from None
            session.steps += 1
            session.seen_far = session.seen_far or far
            session.stopped = action == 0
            session.frame, session.frame_type = rgb_bytes, _image_type(rgb_bytes)
            answer = {"session_id": session_id, "step": session.steps, "request_id": request_id, "action": action,
                      "action_name": ACTION_NAMES[action], "stop": action == 0, "waypoints": waypoints,
                      "state": state}
            session.last = answer
            session.touch()
            store().notify(session)
        answer["timing_ms"] = {"decode": round(t_decode * 1e3, 3), "agent": round(t_agent * 1e3, 3),
                               "server": round((time.perf_counter() - t_start) * 1e3, 3)}
        return Response(json.dumps(answer), media_type="application/json")

    @app.get("/sessions/{session_id}", response_model=StateAnswer, summary="a session's state")
    async def get_session(session_id: str) -> dict:
        s = store().get(session_id)
        return {"session_id": s.id, "memory": s.memory.name, "task": s.task, "goal_placement": s.goal_placement,
                "steps": s.steps, "stopped": s.stopped, "idle_s": round(time.monotonic() - s.last_used, 3),
                "state": agent_state(s.agent), "last": s.last}

    @app.delete("/sessions/{session_id}", summary="end a session")
    async def delete_session(session_id: str) -> dict:
        s = store().get(session_id)
        async with s.lock:  # never drop an agent in the middle of its step
            store().remove(session_id)
        return {"deleted": session_id, "steps": s.steps}

    # ---- the live view --------------------------------------------------------------------------------------
    @app.get("/sessions/{session_id}/map", summary="the session's graph and scan map, for drawing")
    async def session_map(session_id: str) -> dict:
        s = store().get(session_id)
        return _map_json(s)

    @app.get("/sessions/{session_id}/frame", summary="the last RGB frame the robot sent",
             response_class=Response)
    async def session_frame(session_id: str) -> Response:
        s = store().get(session_id)
        data = s.frame or s.goal_png
        return Response(data, media_type=s.frame_type if s.frame else _image_type(s.goal_png),
                        headers={"cache-control": "no-store"})

    @app.get("/sessions/{session_id}/goal", summary="the session's goal image", response_class=Response)
    async def session_goal(session_id: str) -> Response:
        s = store().get(session_id)
        return Response(s.goal_png, media_type=_image_type(s.goal_png))

    @app.get("/sessions/{session_id}/events", summary="server-sent events: the view's data after each step",
             response_class=StreamingResponse)
    async def session_events(session_id: str) -> StreamingResponse:
        store().get(session_id)

        async def stream():
            seen, sent = -1, 0
            while not holder["closing"]:
                version = store().version
                try:
                    s = store().get(session_id)
                except SessionError:
                    yield "event: closed\ndata: {}\n\n"
                    return
                if s.version != seen:
                    seen = s.version
                    snapshot = _view_json(s, sent)
                    sent = snapshot["trajectory_from"] + len(snapshot["trajectory"])
                    yield f"event: state\ndata: {json.dumps(snapshot)}\n\n"
                    continue
                if await store().wait_change(version, KEEPALIVE_S) == version:
                    yield ": keepalive\n\n"

        return StreamingResponse(stream(), media_type="text/event-stream", headers={"cache-control": "no-store"})

    @app.get("/events", summary="server-sent events: the list of sessions, whenever it changes",
             response_class=StreamingResponse)
    async def events() -> StreamingResponse:
        async def stream():
            seen = None
            while not holder["closing"]:
                version = store().version
                listing = {"latest": store().latest, "sessions": store().ids()}
                if listing != seen:
                    seen = listing
                    yield f"event: sessions\ndata: {json.dumps(listing)}\n\n"
                if await store().wait_change(version, KEEPALIVE_S) == version:
                    yield ": keepalive\n\n"

        return StreamingResponse(stream(), media_type="text/event-stream", headers={"cache-control": "no-store"})

    @app.get("/", response_class=HTMLResponse, summary="the live page, following the latest session")
    async def index() -> HTMLResponse:
        return HTMLResponse(_page(None))

    @app.get("/sessions/{session_id}/view", response_class=HTMLResponse, summary="the live page of one session")
    async def view(session_id: str) -> HTMLResponse:
        store().get(session_id)
        return HTMLResponse(_page(session_id))

    app.state.config = config
    app.state.factory = factory
    app.state.memories = memories
    app.state.holder = holder
    guarded = TokenGuard(BodyLimit(app, config.max_body_bytes), config.token)
    guarded.fastapi = app
    return guarded


class _AgentFailed(Exception):
    def __init__(self, cause: Exception) -> None:
        super().__init__(str(cause))
        self.cause = cause


def _guard(fn, field: str):
    """Runs `fn`, turning the agent's input errors into field errors (a reset that fails opens no session)."""

    def run():
        try:
            return fn()
        except FieldError:
            raise
        except (InvalidInputError, MGNavError) as exc:
            raise FieldError(field, str(exc)) from None
        except Exception as exc:  # the agent could not start on this goal: no session is opened
            raise FieldError(field, f"the agent could not start on it ({type(exc).__name__}: {exc})") from None

    return run


def _needs_instances(loaded: LoadedMemory, ids, field: str) -> None:
    if ids is None and hasattr(loaded.segmenter, "categories"):
        raise FieldError(field, "missing; this memory is served with the ground-truth segmenter, which reads the "
                                "built-in world's instance buffer (int32 .npy) with every image")


def _image_type(data: bytes) -> str:
    return "image/jpeg" if data[:2] == b"\xff\xd8" else "image/png"


def _map_json(s: Session) -> dict:
    from mgnav.viz import canvas

    m = s.memory.memory
    g = s.agent.graph
    scan = np.asarray(m.scan_map, dtype=np.float32).reshape(-1, 2)
    if len(scan) > MAP_POINTS:
        scan = scan[:: int(np.ceil(len(scan) / MAP_POINTS))]
    colours = {k: "#%02x%02x%02x" % getattr(canvas, k.upper()) for k in
               ("node", "edge", "blocked", "plan", "trajectory", "start", "goal", "obstacle")}
    return {"session_id": s.id, "memory": s.memory.name,
            "nodes": np.round(np.asarray(g.positions)[:, [0, 2]], 3).tolist(),
            "edges": np.asarray(g.edges).reshape(-1, 2).astype(int).tolist(),
            "radius": float(g.config.radius), "scan": np.round(scan, 2).tolist(), "colours": colours}


def _view_json(s: Session, since: int) -> dict:
    trajectory = s.agent.state.trajectory
    since = since if since <= len(trajectory) else 0
    return {"session_id": s.id, "step": s.steps, "stopped": s.stopped, "action": s.last.get("action_name"),
            "state": agent_state(s.agent), "trajectory_from": since, "trajectory": agent_trajectory(s.agent, since)}


def _page(session_id: str | None) -> str:
    from mgnav.serve.page import render_page

    return render_page(session_id)


def _version() -> str:
    from mgnav import __version__

    return str(__version__)
