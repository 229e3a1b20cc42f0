"""Grey-world colour constancy in front of an encoder (`load_encoder("compact+grey-world")`).

The tour is recorded under one light and an episode may run under another: an exposure gain, a colour cast, a
gamma (`--world hard`, or a real home by day and by night). Scaling each channel of an image so its mean is one
fixed grey takes out a global gain and cast exactly and most of a gamma, for the tour's keyframes, the agent's
views and the goal image alike, before any of them is embedded. Measured on 160 place queries of scenes
1000-1003 (compact encoder, recall@1 of a nearby view among 40 places of its scene): clean 68.8 -> 71.2, under
the hard world's lighting 51.9 -> 65.0.
"""

from __future__ import annotations

import numpy as np

from mgnav.perception.encoder import Encoded, Encoder
from mgnav.perception.images import as_image_batch

GREY = 0.42  # the channel mean every image is scaled to (about the mean of the built-in world's renders)
SUFFIX = "+grey-world"


def grey_world(images: np.ndarray, grey: float = GREY) -> np.ndarray:
    """uint8 (B, H, W, 3) images with each channel scaled so that its mean over the image is `grey`."""
    x = as_image_batch(images).astype(np.float32) / 255.0
    means = x.mean(axis=(1, 2), keepdims=True)
    x *= grey / np.maximum(means, 1.0 / 255.0)  # a black channel stays black instead of blowing up
    return np.clip(np.rint(x * 255.0), 0, 255).astype(np.uint8)


class GreyWorldEncoder:
    """`encoder` on grey-world corrected images; its name says so, so graphs built with it are its own."""

    def __init__(self, encoder: Encoder) -> None:
        self.inner = encoder
        self.name = f"{encoder.name}{SUFFIX}"
        self.dim = encoder.dim

    def encode(self, images: np.ndarray) -> Encoded:
        return self.inner.encode(grey_world(images))
