"""`mgnav recall`: image-to-node localization recall@1 on evaluation scenes, per encoder and retrieval mode.

    mgnav recall --scene-seeds 1000-1004 --encoders compact,random-compact,classical

For every scene: tour it, build one SMG per encoder (same tour, same segmenter), localize random observations
and object goal images, count a hit when the retrieved node's region contains the query camera (see
`mgnav.lab.recall`). Prints a table and writes `recall.json` to --out.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from tqdm import tqdm

from mgnav.errors import ConfigError
from mgnav.io_utils import atomic_write_json
from mgnav.lab.recall import MODES, SceneResult, goal_queries, observation_queries, relit, scene_recall

HELP = "localization recall@1 of encoders x retrieval modes on evaluation scenes"


def _seeds(text: str) -> list[int]:
    try:
        out: set[int] = set()
        for part in text.split(","):
            a, _, b = part.strip().partition("-")
            out.update(range(int(a), int(b or a) + 1))
    except ValueError:
        raise ConfigError(f"--scene-seeds {text!r}: expected A-B or a comma list") from None
    if not out or min(out) < 1000:
        raise ConfigError(f"--scene-seeds {text!r}: recall is measured on evaluation scenes (seeds >= 1000)")
    return sorted(out)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scene-seeds", default="1000-1004", help="evaluation scenes (default %(default)s)")
    p.add_argument("--encoders", default="compact,random-compact,classical", help="comma list of encoder specs")
    p.add_argument("--modes", default=",".join(MODES), help="retrieval modes (default %(default)s)")
    p.add_argument("--queries", type=int, default=100, help="random observations per scene")
    p.add_argument("--goals", type=int, default=30, help="object goal images per scene")
    p.add_argument("--spacing", type=float, default=1.0, help="SMG node spacing d (m)")
    p.add_argument("--radius", type=float, default=0.5, help="SMG region radius r (m)")
    p.add_argument("--seed", type=int, default=0, help="query sampling seed")
    p.add_argument("--segmenter-seed", type=int, default=0)
    p.add_argument("--out", default="runs/recall", help="folder for recall.json and the tour embedding cache")
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--world", default="default", metavar="default|hard|FILE", help="the world profile whose "
                   "lighting the query images are taken under (the tour keeps the scene's own light; default: none)")


def run(args: argparse.Namespace) -> int:
    import torch

    from mgnav.perception import GroundTruthSegmenter, RealismProfile, load_encoder
    from mgnav.sim import CATEGORIES, World, generate_scene
    from mgnav.sim.profile import WorldProfile
    from mgnav.sim.tour import Tour, record_tour
    from mgnav.smg import SmgConfig

    if args.threads:
        torch.set_num_threads(args.threads)
    seeds = _seeds(args.scene_seeds)
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    if not modes or set(modes) - set(MODES):
        raise ConfigError(f"--modes {args.modes!r}: expected a comma list of {MODES}")
    lighting = WorldProfile.resolve(args.world).lighting
    specs = [s.strip() for s in args.encoders.split(",") if s.strip()]
    encoders = [load_encoder(s) for s in specs]
    smg_config = SmgConfig(spacing=args.spacing, radius=args.radius)
    out = Path(args.out)
    total = SceneResult()
    per_scene = {}
    for seed in tqdm(seeds, desc="recall scenes", unit="scene"):
        with World(generate_scene(seed)) as world:
            tour_dir = out / "tours" / world.scene.scene_id  # recorded once, reused by later runs
            tour = Tour.load(tour_dir) if (tour_dir / "meta.json").is_file() else record_tour(world, tour_dir, progress=False)
            segmenter = GroundTruthSegmenter(world.instance_categories, RealismProfile(), seed=args.segmenter_seed,
                                             num_categories=len(CATEGORIES))
            rng = np.random.default_rng([args.seed, seed])
            queries = {"observation": observation_queries(world, args.queries, rng),
                       "goal": goal_queries(world, args.goals, rng)}
            if lighting.enabled:
                queries = {k: relit(q, lighting, np.random.default_rng([args.seed, seed, i]), len(world.instance_categories))
                           for i, (k, q) in enumerate(queries.items())}
            result = scene_recall(tour, queries, encoders, segmenter, smg_config, modes, cache_dir=out / "cache")
        per_scene[seed] = {"|".join(k): [result.hits[k], result.totals[k]] for k in result.hits}
        total.add(result)
    rows = []
    print(f"\nlocalization recall@1 on scenes {args.scene_seeds} (d={args.spacing}, r={args.radius}; "
          f"segmenter: ground truth, default realism profile; queries under the light of world {args.world!r})")
    print("| encoder | mode | observations R@1 | goal images R@1 | nodes |")
    print("|---|---|---|---|---|")
    for enc in encoders:
        for mode in modes:
            o, g = total.recall((enc.name, mode, "observation")), total.recall((enc.name, mode, "goal"))
            no, ng = total.totals.get((enc.name, mode, "observation"), 0), total.totals.get((enc.name, mode, "goal"), 0)
            rows.append({"encoder": enc.name, "spec": specs[encoders.index(enc)], "mode": mode,
                         "observation_recall_at_1": o, "observation_queries": no,
                         "goal_recall_at_1": g, "goal_queries": ng, "nodes": total.nodes[enc.name]})
            print(f"| {enc.name} | {mode} | {100 * o:.1f}% ({no}) | {100 * g:.1f}% ({ng}) | {total.nodes[enc.name]} |")
    atomic_write_json(out / "recall.json", {"args": {k: v for k, v in vars(args).items() if k != "func"},
                                            "rows": rows, "per_scene": per_scene})
    print(f"wrote {out / 'recall.json'}")
    return 0
