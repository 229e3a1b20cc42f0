"""The built-in world plays a robot that drives through `mgnav serve` over HTTP: it sends its goal image, then
RGB, depth and GPS + compass every step, and executes the action it gets back.

    python examples/http_robot.py                          # its own server on a free loopback port
    python examples/http_robot.py --url http://127.0.0.1:8000 [--token T]   # a server you started:
        mgnav serve --memory ~/.cache/mgnav/memory/mgnav_01000/<key>   (the memory of scene 1000)
    python examples/http_robot.py --tiny                   # what CI runs: classical encoder, few steps

The scene, its tour, memory and episodes come from the cache `mgnav eval` uses ($MGNAV_CACHE, else
~/.cache/mgnav; `mgnav.scene_setup.prepare_scene`). While it runs, open the printed URL in a browser to watch
the robot's belief live.
"""

from __future__ import annotations

import argparse
import os

from mgnav.client import NavClient
from mgnav.scene_setup import PreparedScene, default_cache, prepare_scene
from mgnav.sim import NavEnv

SCENE = 1000
TASK = "imagenav"


def drive(url: str, token: str | None, scene: PreparedScene, index: int, max_steps: int) -> dict:
    """One episode of the scene, the agent behind the server."""
    env = NavEnv(task=TASK, scene_seeds=(SCENE,), max_steps=max_steps)
    obs, info = env.reset(seed=index, options={"episode": scene.episodes[index], "world": scene.world})
    with NavClient(url, token=token) as client:
        robot = client.agent(task=TASK)  # reset / act, as MGNavAgent
        robot.reset(obs[env.goal_key], goal_instances=obs["goal_instance"])
        print(f"session {robot.session_id}: watch it at {url}{robot.last['view']}" + (f"?token={token}" if token else ""))
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(robot.act(obs))
            done = terminated or truncated
        s = robot.state
        print(f"last step: node {s['node']}, plan {s['plan']}, mode {s['mode']}, last leg {s['last_leg']}, "
              f"localization confidence {s['localization_confidence']}")
        robot.close()
    return info


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tiny", action="store_true")
    parser.add_argument("--url", help="a running `mgnav serve` (default: start one here)")
    parser.add_argument("--token", default=os.environ.get("MGNAV_SERVE_TOKEN"))
    parser.add_argument("--episode", type=int, default=0)
    args = parser.parse_args()
    from mgnav.perception import load_encoder

    spec = "classical" if args.tiny else "compact"
    max_steps = 16 if args.tiny else 500
    encoder = load_encoder(spec)
    # The scene, its tour and memory (cached, as `mgnav eval --task imagenav` builds them), and its episodes.
    with prepare_scene(SCENE, task=TASK, episodes=args.episode + 1, encoder=encoder, cache=default_cache()) as scene:
        if args.url:
            info = drive(args.url, args.token, scene, args.episode, max_steps)
        else:
            from mgnav.serve import AgentFactory, BackgroundServer, ModelConfig, ServeConfig, create_app

            factory = AgentFactory(ModelConfig(encoder=spec), encoder=encoder)  # (the encoder shared with the set-up)
            app = create_app(ServeConfig(memories=(str(scene.memory_dir),), token=args.token), factory)
            with BackgroundServer(app) as url:
                info = drive(url, args.token, scene, args.episode, max_steps)
    print(f"success {info['success']:.0f}, SPL {info['spl']:.2f}, steps {info['steps']:.0f}, "
          f"distance to goal {info['distance_to_goal']:.2f} m")


if __name__ == "__main__":
    main()
