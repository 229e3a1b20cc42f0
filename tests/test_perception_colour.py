"""Grey-world colour constancy in front of an encoder: a global change of light is taken out, the wrapped
encoder's name says so (graphs built with it are keyed apart), and specs compose."""

from __future__ import annotations

import numpy as np
import pytest

from mgnav.errors import ConfigError
from mgnav.perception import load_encoder
from mgnav.perception.colour import GREY, grey_world
from mgnav.sim.photometric import EpisodeLighting


def _image(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    base = rng.uniform(40, 200, (1, 1, 3))
    return np.clip(base + rng.normal(0, 25, (32, 32, 3)), 0, 255).astype(np.uint8)


def test_a_gain_and_a_colour_cast_are_taken_out():
    image = _image()
    light = EpisodeLighting(gain=1.3, gamma=1.0, cast=np.array([0.9, 1.0, 1.1], np.float32),
                            tints=np.ones((1, 3), np.float32))
    lit = light.apply(image, None)
    before = np.abs(lit.astype(int) - image.astype(int)).mean()
    after = np.abs(grey_world(lit).astype(int) - grey_world(image).astype(int)).mean()
    assert before > 15 and after < 2.5, (before, after)
    means = grey_world(image)[0].reshape(-1, 3).mean(0) / 255.0
    assert np.allclose(means, GREY, atol=0.02)


def test_a_black_channel_stays_black():
    image = _image()
    image[..., 2] = 0
    out = grey_world(image)[0]
    assert out[..., 2].max() == 0 and np.isfinite(out).all()


def test_the_spec_wraps_any_encoder_and_names_it():
    plain, wrapped = load_encoder("classical"), load_encoder("classical+grey-world")
    assert wrapped.name == plain.name + "+grey-world" and wrapped.dim == plain.dim
    images = np.stack([_image(1), _image(2)])
    assert np.allclose(wrapped.encode(images).cls, plain.encode(grey_world(images)).cls)
    with pytest.raises(ConfigError, match="unknown kind"):
        load_encoder("nonsense+grey-world")
