"""Quickstart: a built-in scene, its tour, its Sparse Spatial Memory Graph, localization, a node plan, and one
MG-Nav episode with the shipped models.

    python examples/quickstart.py            # full size
    python examples/quickstart.py --tiny     # what CI runs: the classical encoder, few steps

The tour, graph and episode go into the cache `mgnav eval` uses ($MGNAV_CACHE, else ~/.cache/mgnav), so a second
run, or an evaluation of the same scene, reuses them.
"""

from __future__ import annotations

import argparse

from mgnav.agent import MGNavAgent
from mgnav.perception import ObjectEmbedder, load_encoder
from mgnav.policy import load_policy
from mgnav.scene_setup import default_cache, prepare_scene
from mgnav.sim import NavEnv


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tiny", action="store_true")
    args = parser.parse_args()
    max_steps = 10 if args.tiny else 500

    # 1. A scene set up once: tour -> embeddings -> graph, and an episode (all cached, as `mgnav eval` does).
    encoder = load_encoder("classical" if args.tiny else "compact")
    scene = prepare_scene(1000, task="instance-imagenav", episodes=1, encoder=encoder, cache=default_cache())
    world, memory = scene.world, scene.memory
    graph = memory.graph
    print(f"{world.scene.scene_id}: {len(world.scene.rooms)} rooms, {len(world.scene.objects)} objects")
    print(f"graph: {graph.num_nodes} nodes, {graph.num_edges} edges, {graph.bytes_per_node:.0f} bytes per node")

    # 2. Localize the goal image of an episode and plan a node path to it.
    episode = scene.episodes[0]
    env = NavEnv(task="instance-imagenav", scene_seeds=(1000,), max_steps=max_steps)
    obs, _ = env.reset(seed=0, options={"episode": episode, "world": world})
    goal_cls = encoder.encode(obs["instance_imagegoal"][None]).cls[0]
    goal = graph.localize(goal_cls, mode="keyframe")
    start = graph.nearest_node(episode.start_position)
    print(f"goal image -> node {goal.node} (score {goal.score:.2f}); plan {graph.plan(start, goal.node)}")

    # 3. Run the agent: it localizes itself, plans, and drives with the diffusion policy.
    agent = MGNavAgent(memory, encoder, load_policy(), segmenter=scene.segmenter,
                       object_embedder=ObjectEmbedder(encoder), localizer=scene.localizer)
    agent.reset(obs["instance_imagegoal"], goal_instances=obs["goal_instance"])
    done, info = False, {}
    while not done:
        obs, _, terminated, truncated, info = env.step(agent.act(obs))
        done = terminated or truncated
    print(f"success {info['success']:.0f}, SPL {info['spl']:.2f}, steps {info['steps']:.0f}, "
          f"distance to goal {info['distance_to_goal']:.2f} m")
    scene.close()


if __name__ == "__main__":
    main()
