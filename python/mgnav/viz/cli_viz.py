"""`mgnav viz`: pictures of a graph file or of an evaluation's episodes, and episode videos."""

from __future__ import annotations

import argparse

HELP = "draw a built graph, the episodes of a results folder (PNG), or one episode as a video (MP4)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("what", choices=("graph", "episodes", "video"))
    parser.add_argument("--graph", help="graph: a folder written by `mgnav build`")
    parser.add_argument("--scene-seed", type=int, help="graph: draw it on this built-in scene")
    parser.add_argument("--results", help="episodes / video: a results folder of `mgnav eval`")
    parser.add_argument("--episode", help="video: SCENE_ID:EPISODE_ID (default: the first finished one)")
    parser.add_argument("--limit", type=int, help="episodes: at most this many pictures")
    parser.add_argument("--cache", help="the cache the evaluation used (default ~/.cache/mgnav)")
    parser.add_argument("--out", help="output file (graph, video) or folder (episodes)")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from mgnav.errors import ConfigError
    from mgnav.eval.runner import default_cache

    cache = Path(args.cache) if args.cache else default_cache()
    if args.what == "graph":
        if not args.graph:
            raise ConfigError("viz graph needs --graph FOLDER")
        from mgnav.memory import SceneMemory
        from mgnav.viz.graph_picture import write_graph_picture

        scene = None
        if args.scene_seed is not None:
            from mgnav.sim import generate_scene

            scene = generate_scene(args.scene_seed)
        out = Path(args.out or Path(args.graph) / "graph.png")
        write_graph_picture(SceneMemory.load(args.graph), out, scene)
        print(out)
        return 0
    if not args.results:
        raise ConfigError(f"viz {args.what} needs --results FOLDER")
    from mgnav.viz.results import episode_pictures, episode_video, read_results, safe_name

    if args.what == "episodes":
        paths = episode_pictures(args.results, cache, args.out, args.limit)
        print(f"{len(paths)} pictures in {paths[0].parent if paths else args.out}")
        return 0
    _, records = read_results(args.results)
    if args.episode:
        scene_id, _, episode_id = args.episode.partition(":")
        if not episode_id:
            raise ConfigError(f"--episode {args.episode!r} is not SCENE_ID:EPISODE_ID")
    elif records:
        scene_id, episode_id = records[0]["scene_id"], records[0]["episode_id"]
    else:
        raise ConfigError(f"{args.results} has no finished episode to film")
    out = Path(args.out or Path(args.results) / f"{safe_name(scene_id, episode_id)}.mp4")
    print(episode_video(args.results, scene_id, episode_id, cache, out))
    return 0
