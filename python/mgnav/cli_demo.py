"""`mgnav demo`: the main job on the embedded default, end to end, in a few minutes on a laptop CPU.

Makes an evaluation scene, tours it, builds its Sparse Spatial Memory Graph, runs a few episodes of each task
with the shipped models, prints SR / SPL and writes a picture of the graph, one per episode and a video."""

from __future__ import annotations

import argparse

HELP = "run the whole pipeline on one built-in scene: tour, graph, a few episodes per task, pictures, video"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="mgnav-demo", help="output folder (default ./mgnav-demo)")
    parser.add_argument("--scene-seed", type=int, default=1000, help="an evaluation scene seed (>= 1000)")
    parser.add_argument("--episodes", type=int, default=3, help="episodes per task")
    parser.add_argument("--max-steps", type=int, default=500)
    parser.add_argument("--no-video", action="store_true", help="skip the MP4 (saves a re-run of one episode)")
    parser.add_argument("--cache", help="cache of tours, embeddings and graphs (default: OUT/cache)")
    parser.add_argument("--world", default="default", metavar="default|hard|FILE",
                        help="the world profile the episodes run in (docs/hard_world.md)")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from mgnav.eval.config import TASKS, EvalConfig
    from mgnav.eval.runner import evaluate
    from mgnav.scene_setup import prepare_scene
    from mgnav.viz.graph_picture import write_graph_picture
    from mgnav.viz.results import episode_pictures, episode_video, read_results

    out = Path(args.out)
    cache = Path(args.cache) if args.cache else out / "cache"
    rows = []
    for task in TASKS:
        config = EvalConfig(task=task, episodes=args.episodes, scene_seeds=(args.scene_seed,), max_steps=args.max_steps,
                            world=args.world)
        summary = evaluate(config, out / task, cache=cache)
        rows.append((task, summary))
        episode_pictures(out / task, cache, progress=False)
    # the memory the runs above used (eval's default encoder, segmenter and graph settings), from the cache
    with prepare_scene(args.scene_seed, encoder=EvalConfig().encoder, cache=cache,
                       segmenter=config.world_profile.segmenter) as prepared:
        memory = prepared.memory
        write_graph_picture(memory, out / "graph.png", prepared.scene)
    print()
    print("| task | episodes | SR | SPL | SoftSPL |")
    print("|---|---|---|---|---|")
    for task, s in rows:
        print(f"| {task} | {s['episodes']} | {s['sr']:.1f} | {s['spl']:.1f} | {s['soft_spl']:.1f} |")
    g = memory.graph
    print(f"\ngraph: {g.num_nodes} nodes, {g.num_edges} edges -> {out / 'graph.png'}")
    if not args.no_video:
        _, records = read_results(out / "instance-imagenav")
        first = records[0]
        video = episode_video(out / "instance-imagenav", first["scene_id"], first["episode_id"], cache,
                              out / "episode.mp4")
        print(f"video: {video}")
    print(f"episode pictures: {out}/<task>/pictures/, results: {out}/<task>/summary.json")
    return 0
