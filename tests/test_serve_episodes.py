"""Whole (short) episodes driven through `mgnav serve` over HTTP give the same trajectories and metrics as the
in-process agent of the evaluation on the same episodes, with two robots driving at once (shipped policy and
depth model, classical encoder, few steps: this checks the service, not SR)."""

import threading
from pathlib import Path

import pytest

pytest.importorskip("fastapi")
pytest.importorskip("uvicorn")

from mgnav.client import NavClient  # noqa: E402
from mgnav.eval.config import EvalConfig  # noqa: E402
from mgnav.eval.episode import episode_seed  # noqa: E402
from mgnav.eval.worker import EpisodeWorker  # noqa: E402
from mgnav.serve import AgentFactory, BackgroundServer, ModelConfig, ServeConfig, create_app  # noqa: E402
from mgnav.sim import NavEnv, World, generate_scene  # noqa: E402

SEED = 1000
METRICS = ("success", "spl", "soft_spl", "distance_to_goal", "path_length", "steps", "collisions", "called_stop")


@pytest.fixture(scope="module")
def worker(tmp_path_factory):
    cache = Path(tmp_path_factory.mktemp("serve-episodes"))
    w = EpisodeWorker(EvalConfig(task="imagenav", episodes=2, scene_seeds=(SEED,), max_steps=24, encoder="classical"),
                      cache)
    w.prepare(SEED)
    return w


def _remote_episode(url: str, worker, index: int, out: dict) -> None:
    """What EpisodeWorker.run does, with the agent behind the server and a world of this thread's own."""
    c = worker.config
    world = World(generate_scene(SEED), resolution=c.resolution)
    env = NavEnv(task=c.task, scene_seeds=(SEED,), resolution=c.resolution, max_steps=c.max_steps)
    try:
        obs, info = env.reset(seed=episode_seed(c.seed, SEED, index),
                              options={"episode": worker.scene(SEED).episodes[index], "world": world})
        with NavClient(url) as client:
            robot = client.agent(task=c.task)
            robot.reset(obs[env.goal_key], goal_instances=obs["goal_instance"])
            positions = [env.state.position[[0, 2]].round(3).tolist()]
            done = False
            while not done:
                obs, _, terminated, truncated, info = env.step(robot.act(obs))
                positions.append(env.state.position[[0, 2]].round(3).tolist())
                done = terminated or truncated
            out[index] = {"trajectory": positions, "state": robot.state,
                          **{k: info[k] for k in METRICS}}
            robot.close()
    finally:
        world.close()


def test_http_episodes_match_the_in_process_agent(worker):
    assert worker.goal_check is not None  # ImageNav checks its arrivals by default: the server's agents must too
    local = [worker.run(SEED, i) for i in range(2)]
    factory = AgentFactory(ModelConfig(encoder="classical"), encoder=worker.encoder, policy=worker.policy,
                           depth_model=worker.depth_model, goal_check=worker.goal_check)
    app = create_app(ServeConfig(memories=(str(worker.scene(SEED).memory_dir),)), factory)
    remote: dict[int, dict] = {}
    with BackgroundServer(app) as url:
        robots = [threading.Thread(target=_remote_episode, args=(url, worker, i, remote)) for i in range(2)]
        for r in robots:
            r.start()
        for r in robots:
            r.join(timeout=600)
    assert sorted(remote) == [0, 1]
    for i, record in enumerate(local):
        got = remote[i]
        assert got["trajectory"] == record["trajectory"]
        assert record["steps"] > worker.config.agent_config().pose.initial_spin  # the policy drove, not only the spin
        for key in METRICS:
            if record[key] is None:
                continue
            assert float(got[key]) == pytest.approx(float(record[key]), abs=1e-6), key
        assert got["state"]["relocalizations"] == record["relocalizations"]
        assert got["state"]["blocked_edges"] == record["blocked_edges"]
