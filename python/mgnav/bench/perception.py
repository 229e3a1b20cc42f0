"""`mgnav bench perception`: image encoding cost per image at each encoder's own input size, against the
paper's encoder (DINOv2 ViT-L/14 at 224 px, random weights: only the cost is measured) in the same run."""

from __future__ import annotations

import argparse

import numpy as np
import torch

from mgnav.bench import Row, add_common_arguments, best_of, report
from mgnav.embodiment import DEFAULT

HELP = "encoder throughput (images/s) vs a DINOv2 ViT-L/14 forward at 224 px"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)
    parser.add_argument("--threads", type=int, default=2, help="torch threads (the project's target: 2 cores)")
    parser.add_argument("--batch", type=int, default=64, help="images per encode call for the small encoders")
    parser.add_argument("--encoder", default="compact", help="the encoder measured first (default: the shipped compact)")


def _per_image(encoder, images: np.ndarray, repeat: int) -> float:
    encoder.encode(images[:2])  # warm-up: allocations, thread pool
    return best_of(lambda: encoder.encode(images), repeat=repeat) / len(images)


def run(args: argparse.Namespace) -> int:
    from mgnav.errors import CheckpointError
    from mgnav.perception import ClassicalEncoder, GroundTruthSegmenter, ObjectEmbedder, RealismProfile, load_encoder

    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(0)
    side = DEFAULT.rgb_width  # the simulator's default camera
    batch = 8 if args.quick else args.batch
    repeat = 2 if args.quick else 5
    images = rng.integers(0, 256, (batch, side, side, 3), dtype=np.uint8)

    big = load_encoder("random-dinov2-vitl14", device="cpu", image_size=224, batch_size=2)
    big_n = 2 if args.quick else 4
    t_big = _per_image(big, images[:big_n], repeat=2 if args.quick else 3)
    base = "DINOv2 ViT-L/14 @224 (random weights)"

    try:
        ours = load_encoder(args.encoder, device="cpu", batch_size=batch)
        note = ""
    except CheckpointError as exc:  # no trained weights yet: the same network untrained costs the same
        ours = load_encoder("random-compact", device="cpu", batch_size=batch)
        note = f"untrained ({exc.__class__.__name__})"
    rows = []
    for label, enc, n in (
        (ours.name, ours, batch),
        ("random-dinov2-vits14@224", load_encoder("random-dinov2-vits14", device="cpu", image_size=224, batch_size=8), min(batch, 8)),
        ("classical HSV+HOG", ClassicalEncoder(), min(batch, 16)),
    ):
        t = _per_image(enc, images[:n], repeat)
        size = f"{side}px -> {getattr(enc, 'input_size', (64, 64))[0]}px, batch {n}"
        rows.append(Row(f"encode: {label}", size, t, base, t_big, target=">= 100 img/s" if enc is ours else "",
                        note=f"{1 / t:.0f} img/s; ViT-L {1 / t_big:.2f} img/s {note if enc is ours else ''}".strip()))

    # Object embeddings of one frame with 6 objects: crops batched through the encoder, one full-image pass.
    ids = np.full((side, side), -1, np.int32)
    for k in range(6):
        ids[10 + 18 * k : 26 + 18 * k, 20 + 12 * k : 50 + 12 * k] = k
    instances = GroundTruthSegmenter(np.arange(6), RealismProfile.perfect()).segment(images[0], ids)
    emb = ObjectEmbedder(ours)
    emb.embed(images[0], instances)
    t_obj = best_of(lambda: emb.embed(images[0], instances), repeat=repeat)
    one = ObjectEmbedder(ours)  # baseline: the same embeddings, one encoder call per object crop

    def one_at_a_time() -> None:
        patches = ours.encode(images[0][None]).patches[0]
        for inst in instances:
            one.embed(images[0], [inst], patches=patches)

    t_one = best_of(one_at_a_time, repeat=repeat)
    rows.append(Row(f"object embeddings: {ours.name}", f"1 frame, {len(instances)} objects", t_obj,
                    "one encoder call per object", t_one, note=f"{1 / t_obj:.0f} frames/s"))
    print(report(rows, as_json=args.json))
    return 0
