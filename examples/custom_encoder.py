"""Plug in your own image encoder: anything with `name`, `dim` and `encode(images) -> Encoded` works.

Here a tiny torchvision ResNet-18 (random weights; load yours with `load_state_dict`) gives the CLS-like global
descriptor (pooled features) and the patch grid (the last feature map); the graph is built and queried with it.

    python examples/custom_encoder.py [--tiny]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
import torchvision

from mgnav.memory import build_memory
from mgnav.perception import Encoded, l2_normalise
from mgnav.scene_setup import prepare_scene
from mgnav.smg import SmgConfig


class ResNetEncoder:
    """The `mgnav.perception.Encoder` protocol on a torchvision backbone."""

    def __init__(self, weights: str | None = None) -> None:
        net = torchvision.models.resnet18(weights=None)
        if weights:
            net.load_state_dict(torch.load(weights, map_location="cpu"))
        self.body = torch.nn.Sequential(*list(net.children())[:-2]).eval()
        self.name, self.dim = "resnet18" + (f":{Path(weights).name}" if weights else "-random"), 512

    @torch.inference_mode()
    def encode(self, images: np.ndarray) -> Encoded:
        x = torch.from_numpy(np.ascontiguousarray(images)).permute(0, 3, 1, 2).float() / 255.0
        x = torch.nn.functional.interpolate(x, size=(112, 112), mode="bilinear", align_corners=False)
        x = (x - torch.tensor([0.485, 0.456, 0.406])[:, None, None]) / torch.tensor([0.229, 0.224, 0.225])[:, None, None]
        fmap = self.body(x)  # (B, 512, h, w)
        cls = l2_normalise(fmap.mean((2, 3)).numpy())
        return Encoded(cls=cls, patches=fmap.permute(0, 2, 3, 1).numpy())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tiny", action="store_true", help="query 5 tour frames instead of 20 (what CI runs)")
    parser.add_argument("--weights", help="a resnet18 state_dict to load")
    args = parser.parse_args()
    torch.set_num_threads(2)
    # The scene and its tour as `mgnav eval` caches them; the graph is built here, not cached: the name of a
    # randomly initialised encoder does not say which weights it has.
    scene = prepare_scene(1000, memory=False)
    tour = scene.tour
    encoder = ResNetEncoder(args.weights)
    memory = build_memory(tour, encoder, segmenter=None, config=SmgConfig(spacing=1.0, radius=0.5))
    graph = memory.graph
    print(f"{encoder.name}: graph of {graph.num_nodes} nodes, {graph.dim}-d keyframes")
    # Query with tour frames: each should land on a node whose region contains its camera.
    hits = 0
    frames = range(0, len(tour), max(1, len(tour) // (5 if args.tiny else 20)))
    for i in frames:
        loc = graph.localize(encoder.encode(tour.rgb(i)[None]).cls[0], mode="keyframe")
        hits += np.linalg.norm(graph.positions[loc.node] - tour.positions[i]) <= graph.config.radius + 1e-6
    print(f"tour frames localized within r of their node: {hits}/{len(frames)}")
    scene.close()


if __name__ == "__main__":
    main()
