"""`mgnav localize`: which node of a built graph a query image belongs to, with the candidates' scores."""

from __future__ import annotations

import argparse
import json

HELP = "localize a query image on a built scene memory (hybrid, keyframe or object retrieval)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--graph", required=True, help="a folder written by `mgnav build`")
    parser.add_argument("--image", required=True, help="query RGB image (.png / .jpg)")
    parser.add_argument("--encoder", default=None, help="encoder spec (default: the one the graph was built with)")
    parser.add_argument("--mode", choices=("hybrid", "keyframe", "object"), default="keyframe",
                        help="retrieval mode (object and hybrid need a segmenter; images carry no instance ids)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def run(args: argparse.Namespace) -> int:
    from mgnav.errors import GraphFileError
    from mgnav.memory import SceneMemory
    from mgnav.posed_images import read_image
    from mgnav.perception import load_encoder

    memory = SceneMemory.load(args.graph)
    built_with = memory.graph.metadata.get("encoder")
    encoder = load_encoder(args.encoder or _spec_of(built_with))
    if built_with and encoder.name != built_with:
        raise GraphFileError(
            f"{args.graph} was built with encoder {built_with!r}, not {encoder.name!r}: embeddings would not compare"
        )
    rgb = read_image(args.image)  # header checked first: a 60000 x 60000 PNG is refused, not decoded
    cls = encoder.encode(rgb[None]).cls[0]
    loc = memory.graph.localize(cls, mode=args.mode)
    p = memory.graph.positions[loc.node]
    result = {
        "node": int(loc.node),
        "score": float(loc.score),
        "position": [float(v) for v in p],
        "candidates": [{"node": int(n), "score": float(s)} for n, s in zip(loc.candidates, loc.candidate_scores)],
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(f"node {result['node']} at ({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}) score {loc.score:.3f}")
        for c in result["candidates"]:
            print(f"  candidate node {c['node']:4d}  score {c['score']:.3f}")
    return 0


def _spec_of(encoder_name: str | None) -> str:
    """The load_encoder spec that reproduces an encoder name recorded in a graph (the compact default or a
    classical descriptor); anything else must be given with --encoder."""
    if not encoder_name:
        return "compact"
    for spec in ("classical", "random-compact", "compact"):
        if encoder_name.startswith(spec):
            return spec
    from mgnav.errors import ConfigError

    raise ConfigError(f"the graph was built with encoder {encoder_name!r}; pass the same one with --encoder")
