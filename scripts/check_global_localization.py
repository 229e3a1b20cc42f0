"""How often the initial spin finds the agent: the first 5 episode starts of each task on scenes 1000-1005.

For each start, renders the 12 views of the agent's spin and runs `ScanLocalizer.global_pose` on the scene's
cached memory (built by `mgnav eval`; set MGNAV_CACHE as for the evaluation). Prints the share of starts found
within 0.3 m and the inlier fractions of the misses.
Usage: python scripts/check_global_localization.py [SEEDS] [EPISODES_PER_TASK]
"""

import math
import sys
import time

import numpy as np

from mgnav.eval.config import EvalConfig
from mgnav.eval.worker import EpisodeWorker
from mgnav.scene_setup import default_cache
from mgnav.scan_match import ScanLocalizer
from mgnav.sim.seeds import parse_seeds


def main() -> None:
    seeds = parse_seeds(sys.argv[1] if len(sys.argv) > 1 else "1000-1005")
    per_task = int(sys.argv[2]) if len(sys.argv) > 2 else 5
    turn = math.radians(30.0)
    errors, inliers, spent = [], [], 0.0
    for task in ("instance-imagenav", "imagenav"):
        worker = EpisodeWorker(EvalConfig(task=task, scene_seeds=tuple(seeds), episodes=10 * len(seeds)), default_cache())
        for seed in seeds:
            scene = worker.scene(seed)
            memory, world = scene.memory, scene.world
            localizer = ScanLocalizer(memory.scan_map, memory.scan_seeds)
            for episode in scene.episodes[:per_task]:
                p, yaw0 = np.asarray(episode.start_position), episode.start_yaw
                views = [(world.render(p, yaw0 + k * turn)["depth"], (0.0, 0.0, math.remainder(k * turn, 2 * math.pi)))
                         for k in range(12)]
                t0 = time.perf_counter()
                found = localizer.global_pose(views)
                spent += time.perf_counter() - t0
                (x, z, _), fraction = found if found is not None else ((math.inf, math.inf, 0.0), 0.0)
                errors.append(math.hypot(x - p[0], z - p[2]))
                inliers.append(fraction)
    errors, inliers = np.array(errors), np.array(inliers)
    ok = errors < 0.3
    print(f"{ok.sum()} of {len(ok)} starts found within 0.3 m; {spent / len(ok):.2f} s per spin")
    print(f"inlier fraction of the found: min {inliers[ok].min():.2f}; of the misses: {np.round(inliers[~ok], 2).tolist()}")


if __name__ == "__main__":
    main()
