"""Quickstart: a built-in scene, its tour, its Sparse Spatial Memory Graph, localization, a node plan, and one
MG-Nav episode with the shipped models.

    python examples/quickstart.py            # full size
    python examples/quickstart.py --tiny     # what CI runs: small images, few steps
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from mgnav.agent import MGNavAgent
from mgnav.eval.episode import EpisodeWorker
from mgnav.eval.config import EvalConfig
from mgnav.sim import NavEnv


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tiny", action="store_true")
    args = parser.parse_args()
    cache = Path(tempfile.mkdtemp(prefix="mgnav-quickstart-"))
    max_steps = 10 if args.tiny else 500

    # 1. The evaluation harness's worker prepares a scene once: tour -> embeddings -> graph (all cached).
    config = EvalConfig(task="instance-imagenav", episodes=1, scene_seeds=(1000,), max_steps=max_steps,
                        encoder="classical" if args.tiny else "compact")
    worker = EpisodeWorker(config, cache)
    scene = worker._load_scene(1000)
    world, memory = scene["world"], scene["memory"]
    graph = memory.graph
    print(f"{world.scene.scene_id}: {len(world.scene.rooms)} rooms, {len(world.scene.objects)} objects")
    print(f"graph: {graph.num_nodes} nodes, {graph.num_edges} edges, {graph.bytes_per_node:.0f} bytes per node")

    # 2. Localize the goal image of an episode and plan a node path to it.
    episode = scene["episodes"][0]
    env = NavEnv(task=config.task, scene_seeds=(1000,), max_steps=max_steps)
    obs, _ = env.reset(seed=0, options={"episode": episode, "world": world})
    goal_cls = worker.encoder.encode(obs["instance_imagegoal"][None]).cls[0]
    goal = graph.localize(goal_cls, mode="keyframe")
    start = graph.nearest_node(episode.start_position)
    print(f"goal image -> node {goal.node} (score {goal.score:.2f}); plan {graph.plan(start, goal.node)}")

    # 3. Run the agent: it localizes itself, plans, and drives with the diffusion policy.
    agent = MGNavAgent(memory, worker.encoder, worker.policy, segmenter=scene["segmenter"],
                       object_embedder=worker.object_embedder, depth_model=worker.depth_model)
    agent.reset(obs["instance_imagegoal"], goal_instances=obs["goal_instance"])
    done, info = False, {}
    while not done:
        obs, _, terminated, truncated, info = env.step(agent.act(obs))
        done = terminated or truncated
    print(f"success {info['success']:.0f}, SPL {info['spl']:.2f}, steps {info['steps']:.0f}, "
          f"distance to goal {info['distance_to_goal']:.2f} m")


if __name__ == "__main__":
    main()
