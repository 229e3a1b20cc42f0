"""The Rust rasterizer against pybullet's TinyRenderer on fixed views (each room's centre, three headings,
pitches -0.3 / 0 / 0.25): per scene and image size, the share of pixels with depth within 1 cm and with equal
instance ids (mean and worst view), the mean absolute RGB difference, and the compact encoder's embedding cosine
between the two renders (mean and min). The table of docs/renderer.md.

    python scripts/renderer_agreement.py --scenes 1000,1001,1 --sizes 64,128
"""

from __future__ import annotations

import argparse

import numpy as np

from mgnav.perception import load_encoder
from mgnav.sim import generate_scene
from mgnav.sim.raster import RasterRenderer, reference_views
from mgnav.sim.render import CameraConfig, SceneRenderer


def agreement(seed: int, size: int, encoder) -> str:
    scene = generate_scene(seed)
    camera = CameraConfig(width=size, height=size)
    ref, ours = SceneRenderer(scene, camera), RasterRenderer(scene, camera)
    try:
        pairs = [(ref.render(*v), ours.render(*v)) for v in reference_views(scene)]
    finally:
        ref.close()
        ours.close()
    depth = np.array([(np.abs(a["depth"] - b["depth"]) < 0.01).mean() for a, b in pairs]) * 100
    ids = np.array([(a["instance"] == b["instance"]).mean() for a, b in pairs]) * 100
    rgb = np.mean([np.abs(a["rgb"].astype(int) - b["rgb"].astype(int)).mean() for a, b in pairs])
    ca = encoder.encode(np.stack([a["rgb"] for a, _ in pairs])).cls
    cb = encoder.encode(np.stack([b["rgb"] for _, b in pairs])).cls
    cos = (ca * cb).sum(1)
    return (f"| {scene.scene_id} | {size} | {len(pairs)} | {depth.mean():.3f} % / {depth.min():.3f} % | "
            f"{ids.mean():.3f} % / {ids.min():.3f} % | {rgb:.3f} | {cos.mean():.4f} / {cos.min():.4f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenes", default="1000,1001,1", help="scene seeds, comma separated")
    parser.add_argument("--sizes", default="64,128", help="square image sides in pixels, comma separated")
    args = parser.parse_args()
    encoder = load_encoder("compact")
    print("| scene | size | views | depth < 1 cm (mean / worst view) | ids equal (mean / worst) | mean abs RGB diff "
          "| encoder cosine (mean / min) |")
    print("|---|---|---|---|---|---|---|")
    for seed in (int(s) for s in args.scenes.split(",")):
        for size in (int(s) for s in args.sizes.split(",")):
            print(agreement(seed, size, encoder), flush=True)


if __name__ == "__main__":
    main()
