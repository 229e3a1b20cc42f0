"""`mgnav serve` over real HTTP (uvicorn in a thread on a free loopback port) on a tiny built-in scene, with the
classical encoder and a scripted local policy: the API, its guards and its errors, not the trained weights."""

import io
import json
import threading
import time
from types import SimpleNamespace
from urllib.request import Request, urlopen

import numpy as np
import pytest

pytest.importorskip("fastapi")
pytest.importorskip("uvicorn")

from mgnav.client import NavClient, ServerError  # noqa: E402
from mgnav.embodiment import Embodiment  # noqa: E402
from mgnav.errors import ConfigError  # noqa: E402
from mgnav.memory import build_memory  # noqa: E402
from mgnav.perception import load_encoder, make_segmenter  # noqa: E402
from mgnav.policy import PolicyStep  # noqa: E402
from mgnav.serve import AgentFactory, BackgroundServer, ModelConfig, ServeConfig, create_app  # noqa: E402
from mgnav.serve.camera import agent_embodiment, expected_frame  # noqa: E402
from mgnav.serve.decode import decode_depth  # noqa: E402
from mgnav.serve.errors import FieldError  # noqa: E402
from mgnav.serve.probes import run_probes  # noqa: E402
from mgnav.sim import NavEnv, World, generate_episodes, generate_scene, record_tour  # noqa: E402
from mgnav.smg import SmgConfig  # noqa: E402

SIZE = 64
TOKEN = "secret-token-1"
# The built-in robot rendered at SIZE px, the size of the scripted policy below
CAMERA = Embodiment().replace(name="mgnav-64", rgb_width=SIZE, rgb_height=SIZE, depth_width=SIZE, depth_height=SIZE)


class StraightPolicy:
    """Point-goal: a straight line to the goal. Image-goal: stop."""

    config = SimpleNamespace(obs_size=(SIZE, SIZE))

    def reset(self):
        pass

    def pointgoal(self, rgb, depth, goal_fl):
        w = np.linspace(0, 1, 8)[1:, None] * np.asarray(goal_fl, float)[None]
        return PolicyStep(w, w[None], np.zeros(1), False)

    def imagegoal(self, rgb, depth, goal_rgb):
        w = np.zeros((7, 2))
        return PolicyStep(w, w[None], np.zeros(1), True)


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    root = tmp_path_factory.mktemp("serve")
    world = World(generate_scene(1000), resolution=SIZE)
    tour = record_tour(world, root / "tour", progress=False)
    encoder = load_encoder("classical")
    segmenter = make_segmenter("gt-perfect", categories=world.instance_categories, seed=1000)
    memory = build_memory(tour, encoder, segmenter, SmgConfig(spacing=1.0, radius=0.5), cache_dir=root / "cache",
                          metadata={"scene_id": world.scene.scene_id})
    memory.save(root / "place")
    episodes = generate_episodes("imagenav", [world], 2, seed=0, progress=False)
    yield SimpleNamespace(world=world, encoder=encoder, memory_dir=root / "place", episodes=episodes)
    world.close()


def _factory(scene):
    return AgentFactory(ModelConfig(encoder="classical"), encoder=scene.encoder, policy=StraightPolicy())


@pytest.fixture
def client(server):
    with NavClient(server.url, token=TOKEN) as c:
        yield c


@pytest.fixture(scope="module")
def server(scene):
    app = create_app(ServeConfig(memories=(str(scene.memory_dir),), token=TOKEN, max_sessions=3,
                                 max_body_bytes=1 << 20, embodiment=CAMERA), _factory(scene))
    with BackgroundServer(app) as url:
        yield SimpleNamespace(url=url, app=app)


def _env_obs(scene, index=0):
    env = NavEnv(task="imagenav", scene_seeds=(1000,), resolution=SIZE, max_steps=60)
    obs, _ = env.reset(seed=index, options={"episode": scene.episodes[index], "world": scene.world})
    return env, obs


def _step(client, sid, obs, **kw):
    return client.step(sid, obs["rgb"], obs["depth"], gps=obs["gps"], compass=obs["compass"],
                       instance=obs["instance"], **kw)


def test_each_sessions_agent_runs_as_the_served_embodiment(scene):
    factory = _factory(scene)
    robot = agent_embodiment("habitat-imagenav")
    agent, _ = factory.new_agent(factory.load_memory(scene.memory_dir), "imagenav", embodiment=robot)
    assert agent.embodiment == robot and not robot.normalized_depth  # the server hands it metres
    assert agent.frames.size == (SIZE, SIZE)  # 256 px frames fitted to the policy's input


def test_health_openapi_and_a_short_episode(scene, server, client):
    health = client.health()
    assert health["status"] == "ok" and health["expected_frame"]["width"] == SIZE
    spec = client.request("GET", "/openapi.json")
    assert {"/sessions", "/sessions/{session_id}/step", "/sessions/{session_id}", "/health"} <= set(spec["paths"])
    env, obs = _env_obs(scene)
    made = client.create_session(obs["imagegoal"], goal_instance=obs["goal_instance"])
    sid = made["session_id"]
    assert made["goal_placement"] == "view" and made["state"]["goal_node"] is not None
    answers = []
    for n in range(14):
        answer = _step(client, sid, obs, request_id=f"r{n}")
        answers.append(answer)
        assert answer["session_id"] == sid and answer["step"] == n + 1 and answer["request_id"] == f"r{n}"
        if answer["stop"]:
            break
        obs, *_ = env.step(answer["action"])
    assert [a["action_name"] for a in answers[:11]] == ["turn_left"] * 11  # the localization spin
    last = answers[-1]["state"]
    assert last["pose"] is not None and last["node"] is not None and not last["localizing"]
    assert answers[-1]["waypoints"] and len(answers[-1]["waypoints"][0]) == 2
    got = client.state(sid)
    assert got["steps"] == len(answers) and got["state"]["node"] == last["node"]
    assert client.delete(sid) == {"deleted": sid, "steps": len(answers)}
    with pytest.raises(ServerError) as err:
        client.state(sid)
    assert err.value.status == 404 and err.value.field == "session_id"


def test_the_embodiment_sets_the_frame_and_any_camera_is_served(tmp_path):
    policy = SimpleNamespace(config=SimpleNamespace(obs_size=(128, 128)))  # the shipped policy's input size
    frame = expected_frame(policy)  # default: the built-in robot
    assert (frame.width, frame.height, frame.hfov_deg, frame.max_depth, frame.depth_unit) == (128, 128, 90.0, 10.0, "metric")
    assert (frame.depth_width, frame.depth_height, frame.depth_hfov_deg) == (128, 128, 90.0)
    # other cameras are sent at their own sizes: the agent fits them to its models
    hm3d = expected_frame(policy, "habitat-hm3d-iin")
    assert (hm3d.width, hm3d.height, hm3d.hfov_deg, hm3d.depth_hfov_deg, hm3d.depth_unit) == (360, 640, 42.0, 58.0, "normalised")
    assert agent_embodiment("habitat-hm3d-iin") == Embodiment.preset("habitat-hm3d-iin").replace(normalized_depth=False)
    two = expected_frame(policy, Embodiment(rgb_width=64, rgb_height=48, depth_width=32, depth_height=24))
    buf = io.BytesIO()
    np.save(buf, np.full((24, 32), 2.0, np.float32))
    assert decode_depth("depth", buf.getvalue(), two).shape == (24, 32, 1)  # depth at the depth camera's size
    with pytest.raises(FieldError, match="depth camera is expected to give 128x128"):
        decode_depth("depth", buf.getvalue(), frame)
    with pytest.raises(ConfigError, match="unknown embodiment"):
        ServeConfig(memories=("m",), embodiment="no-such-robot")
    # habitat's normalised depth at the built-in camera's size is supported, from a JSON file as well
    path = tmp_path / "robot.json"
    Embodiment(name="my-robot", normalized_depth=True, min_depth=0.5, max_depth=5.0).save(path)
    frame = expected_frame(policy, ServeConfig(memories=("m",), embodiment=str(path)).embodiment)
    assert (frame.depth_unit, frame.min_depth, frame.max_depth, frame.embodiment) == ("normalised", 0.5, 5.0, "my-robot")
    buf = io.BytesIO()
    np.save(buf, np.full((128, 128), 0.5, np.float32))
    assert float(decode_depth("depth", buf.getvalue(), frame).max()) == pytest.approx(2.75)  # 0.5 + 0.5 * 4.5
    buf = io.BytesIO()
    np.save(buf, np.full((128, 128), 2.0, np.float32))
    with pytest.raises(FieldError, match="normalised"):
        decode_depth("depth", buf.getvalue(), frame)


def test_bad_inputs_get_4xx_naming_the_field_and_the_session_survives(server):
    results = run_probes(server.url, token=TOKEN)
    assert len(results) >= 20
    failed = [(r.probe.name, r.status, r.answer) for r in results if not r.passed]
    assert not failed
    assert all(r.status < 500 for r in results)
    assert all("detail" in r.answer for r in results if r.status >= 400)


def test_sessions_do_not_share_blocked_edges_or_steps(scene, server, client):
    env, obs = _env_obs(scene)
    a = client.create_session(obs["imagegoal"], goal_instance=obs["goal_instance"])["session_id"]
    b = client.create_session(obs["imagegoal"], goal_instance=obs["goal_instance"])["session_id"]
    try:
        store = server.app.fastapi.state.holder["store"]
        agent_a, agent_b = store.get(a).agent, store.get(b).agent
        assert agent_a.graph is not agent_b.graph
        edge = tuple(int(v) for v in agent_a.graph.edges[0])
        agent_a.graph.block_edge(*edge)  # what the agent does on a stall
        assert agent_a.graph.blocked_edges and not agent_b.graph.blocked_edges
        assert not server.app.fastapi.state.memories[scene.memory_dir.name].memory.graph.blocked_edges
        assert _step(client, a, obs)["step"] == 1 and _step(client, a, obs)["step"] == 2
        assert _step(client, b, obs)["step"] == 1
    finally:
        client.delete(a)
        client.delete(b)


def test_a_failing_agent_closes_its_session_only(scene, server, client):
    env, obs = _env_obs(scene)
    bad = client.create_session(obs["imagegoal"], goal_instance=obs["goal_instance"])["session_id"]
    good = client.create_session(obs["imagegoal"], goal_instance=obs["goal_instance"])["session_id"]
    store = server.app.fastapi.state.holder["store"]

    def boom(observation):
        raise RuntimeError("simulated agent crash")

    store.get(bad).agent.act = boom
    with pytest.raises(ServerError) as err:
        _step(client, bad, obs)
    assert err.value.status == 409 and "simulated agent crash" in err.value.detail
    with pytest.raises(ServerError) as gone:
        client.state(bad)
    assert gone.value.status == 404
    assert _step(client, good, obs)["step"] == 1  # the other session, and the worker, carry on
    assert client.health()["status"] == "ok"
    client.delete(good)


def test_session_cap_and_idle_timeout(scene):
    app = create_app(ServeConfig(memories=(str(scene.memory_dir),), max_sessions=1, idle_timeout=1.0,
                                 embodiment=CAMERA), _factory(scene))
    with BackgroundServer(app) as url, NavClient(url) as client:
        env, obs = _env_obs(scene)
        first = client.create_session(obs["imagegoal"], goal_instance=obs["goal_instance"])["session_id"]
        with pytest.raises(ServerError) as err:
            client.create_session(obs["imagegoal"], goal_instance=obs["goal_instance"])
        assert err.value.status == 429
        time.sleep(1.3)
        second = client.create_session(obs["imagegoal"], goal_instance=obs["goal_instance"])["session_id"]
        assert client.sessions()["sessions"][0]["session_id"] == second
        with pytest.raises(ServerError) as gone:
            client.state(first)
        assert gone.value.status == 404 and "idle" in gone.value.detail


def test_live_page_and_its_event_stream_follow_steps(scene, server, client):
    env, obs = _env_obs(scene)
    sid = client.create_session(obs["imagegoal"], goal_instance=obs["goal_instance"])["session_id"]
    page = urlopen(Request(f"{server.url}/sessions/{sid}/view?token={TOKEN}"), timeout=10).read().decode()
    assert "EventSource" in page and json.dumps(sid) in page
    drawn = client.request("GET", f"/sessions/{sid}/map")
    assert len(drawn["nodes"]) >= 2 and drawn["edges"] and drawn["scan"]
    events = []

    def listen():
        with urlopen(Request(f"{server.url}/sessions/{sid}/events?token={TOKEN}"), timeout=20) as stream:
            for raw in stream:
                line = raw.decode().strip()
                if line.startswith("data:"):
                    events.append(json.loads(line[5:]))
                    if len(events) == 2:
                        return

    listener = threading.Thread(target=listen, daemon=True)
    listener.start()
    time.sleep(0.3)
    _step(client, sid, obs)
    listener.join(timeout=20)
    assert [e["step"] for e in events] == [0, 1]
    assert client.request("GET", f"/sessions/{sid}/frame")[:4] == b"\x89PNG"
    client.delete(sid)


def _browser():
    import shutil

    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    if chromium is None or driver is None:
        pytest.skip("headless browser test needs Debian's chromium and chromium-driver "
                    "(apt-get install -y chromium chromium-driver)")
    webdriver = pytest.importorskip("selenium.webdriver")
    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1000,760"):
        options.add_argument(arg)
    return webdriver.Chrome(options=options, service=webdriver.ChromeService(executable_path=driver))


def test_live_page_in_a_headless_browser_redraws_its_map_after_steps(scene, server, client):
    from selenium.webdriver.support.ui import WebDriverWait

    env, obs = _env_obs(scene)
    sid = client.create_session(obs["imagegoal"], goal_instance=obs["goal_instance"])["session_id"]
    browser = _browser()
    try:
        wait = WebDriverWait(browser, 30)
        browser.get(f"{server.url}/?token={TOKEN}")  # the index page follows the newest session
        wait.until(lambda b: b.find_element("id", "map").get_attribute("data-step") == "0")
        assert browser.find_element("tag name", "body").get_attribute("data-session") == sid
        before = browser.execute_script("return document.getElementById('map').toDataURL()")
        for _ in range(13):  # past the localization spin: a believed pose and a plan to draw
            answer = _step(client, sid, obs)
            obs, *_ = env.step(answer["action"])
        wait.until(lambda b: b.find_element("id", "map").get_attribute("data-step") == "13")
        assert int(browser.find_element("id", "map").get_attribute("data-points")) >= 1
        assert browser.execute_script("return document.getElementById('map').toDataURL()") != before
        assert "step 13" in browser.find_element("id", "status").text
        wait.until(lambda b: b.execute_script("return document.getElementById('frame').naturalWidth") == SIZE)
    finally:
        browser.quit()
        client.delete(sid)
