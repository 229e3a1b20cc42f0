"""`mgnav build`: a scene memory (SMG + keyframe views) from a recorded tour or a folder of posed images."""

from __future__ import annotations

import argparse

HELP = "build a Sparse Spatial Memory Graph from a tour folder or from posed RGB images (TUM / COLMAP)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--tour", help="a tour folder written by `mgnav tour`")
    src.add_argument("--images", help="a folder of RGB images (needs --poses)")
    parser.add_argument("--poses", help="pose file: TUM 'name tx ty tz qx qy qz qw', COLMAP images.txt or images.bin")
    parser.add_argument("--pose-format", choices=("auto", "tum", "colmap", "colmap-bin"), default="auto")
    parser.add_argument("--max-time-diff", type=float, default=0.02,
                        help="TUM: pair an image with the pose nearest its timestamp within this many seconds")
    parser.add_argument("--up", choices=("y", "z", "-y"), default="y", help="world up axis of the pose file")
    parser.add_argument("--encoder", default="compact", help="encoder spec (see mgnav.perception.load_encoder)")
    parser.add_argument("--segmenter", default="auto",
                        help="'auto' (ground truth for tours, none for images), 'none', 'gt', or 'owlv2:FOLDER,sam:FOLDER'")
    parser.add_argument("--spacing", type=float, default=1.0, help="node spacing d (m)")
    parser.add_argument("--radius", type=float, default=0.5, help="region radius r (m)")
    parser.add_argument("--out", required=True, help="output folder: graph.smg, keyframes.npz, graph.png")
    parser.add_argument("--cache", help="embedding cache folder (default ~/.cache/mgnav)")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from mgnav.errors import ConfigError
    from mgnav.eval.runner import default_cache
    from mgnav.memory import build_memory, check_output_folder
    from mgnav.perception import load_encoder
    from mgnav.smg import SmgConfig
    from mgnav.viz.graph_picture import write_graph_picture

    if args.images and not args.poses:
        raise ConfigError("--images needs --poses (a TUM or COLMAP pose file)")
    check_output_folder(Path(args.out))  # before the work, not after it
    if args.tour:
        from mgnav.sim import Tour

        source = Tour.load(args.tour)
    else:
        from mgnav.posed_images import load_posed_images

        source = load_posed_images(args.images, args.poses, args.pose_format, args.up, max_dt=args.max_time_diff)
    encoder = load_encoder(args.encoder)
    segmenter = _segmenter(args.segmenter, source)
    config = SmgConfig(spacing=args.spacing, radius=args.radius)
    memory = build_memory(source, encoder, segmenter, config, cache_dir=args.cache or default_cache(), progress=True)
    folder = memory.save(args.out)
    write_graph_picture(memory, folder / "graph.png")
    g = memory.graph
    print(f"graph: {g.num_nodes} nodes, {len(g.edges)} edges, {len(g.keyframes)} keyframes, "
          f"{len(g.objects)} objects, {g.bytes_per_node:.0f} bytes/node -> {folder}")
    return 0


def _segmenter(spec: str, source):
    """The segmenter named by `spec`; 'auto' uses the world's instance buffer when the source is a built-in tour."""
    from mgnav.errors import ConfigError
    from mgnav.perception import make_segmenter

    categories = _instance_categories(source)
    if spec == "auto":
        spec = "gt" if categories is not None else "none"
    if spec.startswith("gt") and categories is None:
        raise ConfigError(f"--segmenter {spec} needs a tour of the built-in world (posed images carry no instance ids)")
    return make_segmenter(spec, categories=categories)


def _instance_categories(source):
    """Instance id -> category id of the built-in scene a tour was recorded in, or None."""
    seed = getattr(source, "meta", {}).get("scene_seed") if hasattr(source, "instance") else None
    if seed is None or seed < 0:
        return None
    from mgnav.sim import generate_scene

    return generate_scene(int(seed)).object_categories()
