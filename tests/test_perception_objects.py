from __future__ import annotations

import numpy as np
import pytest
import torch

from mgnav.errors import ConfigError, InvalidInputError
from mgnav.perception import (
    ClassicalEncoder,
    GroundTruthSegmenter,
    Instance,
    ObjectEmbedder,
    RealismProfile,
    embed_tour,
    load_encoder,
)

torch.set_num_threads(1)


def _frame(seed: int = 0, side: int = 64):
    """An image with three coloured rectangles and its instance buffer (id 0 is a wall: category -1)."""
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 40, (side, side, 3), dtype=np.uint8)
    ids = np.full((side, side), -1, np.int32)
    ids[:, :8] = 0
    boxes = {1: (5, 25, 10, 30), 2: (30, 60, 35, 60), 3: (2, 5, 50, 53)}  # id 3 is 9 px: "small"
    for inst, (y0, y1, x0, x1) in boxes.items():
        ids[y0:y1, x0:x1] = inst
        rgb[y0:y1, x0:x1] = (60 * inst, 200 - 40 * inst, 90)
    return rgb, ids


CATEGORIES = np.array([-1, 4, 7, 2])


def test_perfect_profile_reports_every_object_and_no_structure():
    rgb, ids = _frame()
    seg = GroundTruthSegmenter(CATEGORIES, RealismProfile.perfect(), num_categories=10)
    out = seg.segment(rgb, ids)
    assert sorted(i.category for i in out) == [2, 4, 7]
    for inst in out:
        assert inst.mask.dtype == bool and inst.mask.shape == ids.shape and inst.score == 1.0


def test_default_profile_is_not_perfect_and_deterministic():
    p = RealismProfile()
    assert p.miss_rate > 0 and p.confusion_rate > 0 and p.erode_px > 0 and p.min_area_px > 9
    rgb, ids = _frame()
    seg = GroundTruthSegmenter(CATEGORIES, p, seed=1, num_categories=10)
    out = seg.segment(rgb, ids)
    assert 3 not in {i.category for i in out if i.mask.sum() < 20}  # the 9 px object is dropped
    for inst in out:  # masks eroded: strictly inside the ground truth
        assert inst.mask.sum() < (ids >= 1).sum()
    again = seg.segment(rgb, ids)
    assert [(i.category, i.score) for i in out] == [(i.category, i.score) for i in again]


def test_realism_rates_are_roughly_those_asked():
    p = RealismProfile(miss_rate=0.3, confusion_rate=0.2, erode_px=0, min_area_px=1)
    seg = GroundTruthSegmenter(np.arange(200) % 10, p, num_categories=10)
    ids = np.arange(200, dtype=np.int32).reshape(10, 20).repeat(4, 0).repeat(4, 1)
    out = seg.segment(np.zeros((*ids.shape, 3), np.uint8), ids)
    assert 0.2 < 1 - len(out) / 200 < 0.4
    truth = {int(ids[inst.mask][0]) % 10 for inst in out}
    wrong = sum(int(ids[i.mask][0]) % 10 != i.category for i in out) / len(out)
    assert 0.1 < wrong < 0.3 and truth
    assert np.mean([i.score for i in out if int(ids[i.mask][0]) % 10 != i.category]) < np.mean(
        [i.score for i in out if int(ids[i.mask][0]) % 10 == i.category]
    )


def test_segmenter_rejects_bad_input():
    rgb, ids = _frame()
    seg = GroundTruthSegmenter(CATEGORIES)
    with pytest.raises(InvalidInputError, match="instance buffer"):
        seg.segment(rgb)
    with pytest.raises(InvalidInputError, match=r"shape \(64, 64\)"):
        seg.segment(rgb, ids[:10])
    with pytest.raises(InvalidInputError, match="no category"):
        seg.segment(rgb, ids + 10)
    with pytest.raises(ConfigError, match="miss_rate"):
        RealismProfile(miss_rate=1.5)


def test_object_embeddings_shape_norm_and_mixing():
    enc = load_encoder("random-compact", device="cpu")
    rgb, ids = _frame()
    instances = GroundTruthSegmenter(CATEGORIES, RealismProfile.perfect()).segment(rgb, ids)
    cats, emb = ObjectEmbedder(enc).embed(rgb, instances)
    assert cats.dtype == np.int32 and emb.dtype == np.float32 and emb.shape == (3, enc.dim)
    np.testing.assert_allclose(np.linalg.norm(emb, axis=1), 1.0, atol=1e-5)
    crop_only = ObjectEmbedder(enc, cls_weight=1.0).embed(rgb, instances)[1]
    pool_only = ObjectEmbedder(enc, cls_weight=0.0).embed(rgb, instances)[1]
    assert not np.allclose(crop_only, pool_only)
    # the mix lies between its two parts
    assert (np.sum(emb * crop_only, 1) > np.sum(pool_only * crop_only, 1) - 1e-6).all()
    empty_c, empty_e = ObjectEmbedder(enc).embed(rgb, [])
    assert empty_c.shape == (0,) and empty_e.shape == (0, enc.dim)


def test_object_embedder_rejects_mismatched_masks():
    enc = ClassicalEncoder()
    rgb, _ = _frame()
    with pytest.raises(InvalidInputError, match=r"does not match the image \(64, 64\)"):
        ObjectEmbedder(enc).embed(rgb, [Instance(np.ones((32, 32), bool), 1, 1.0)])
    with pytest.raises(InvalidInputError, match="empty mask"):
        ObjectEmbedder(enc).embed(rgb, [Instance(np.zeros((64, 64), bool), 1, 1.0)])
    with pytest.raises(ConfigError):
        ObjectEmbedder(enc, cls_weight=2.0)


class _Tour:
    def __init__(self, n: int = 5):
        self._frames = [_frame(seed) for seed in range(n)]
        self.positions = np.arange(n * 3, dtype=np.float32).reshape(n, 3)
        self.rotations = np.tile(np.array([0, 0, 0, 1], np.float32), (n, 1))
        self.renders = 0

    def __len__(self):
        return len(self._frames)

    def rgb(self, i):
        self.renders += 1
        return self._frames[i][0]

    def instance(self, i):
        return self._frames[i][1]


class _CountingEncoder:
    def __init__(self, inner):
        self.inner, self.name, self.dim, self.calls = inner, inner.name, inner.dim, 0
        self.input_size = inner.input_size

    def encode(self, images):
        self.calls += 1
        return self.inner.encode(images)


def test_tour_embeddings_are_cached_per_encoder_and_segmenter(tmp_path):
    tour = _Tour()
    enc = _CountingEncoder(load_encoder("random-compact", device="cpu"))
    seg = GroundTruthSegmenter(CATEGORIES, RealismProfile.perfect())
    first = embed_tour(tour, enc, seg, cache_dir=tmp_path, batch_size=2)
    assert first.cls.shape == (5, enc.dim)
    assert len(first.object_frame) == 15 and set(first.object_frame.tolist()) == set(range(5))
    calls = enc.calls
    again = embed_tour(tour, enc, seg, cache_dir=tmp_path)
    assert enc.calls == calls  # served from disk, no forward pass
    np.testing.assert_array_equal(again.object_embedding, first.object_embedding)
    other = embed_tour(tour, enc, GroundTruthSegmenter(CATEGORIES, RealismProfile()), cache_dir=tmp_path)
    assert enc.calls > calls and len(other.object_frame) < 15  # another profile is another key
    no_objects = embed_tour(tour, enc, None)
    assert len(no_objects.object_frame) == 0 and no_objects.object_embedding.shape == (0, enc.dim)
    assert len(list(tmp_path.glob("tour-*.npz"))) == 2 and not list(tmp_path.glob(".*tmp"))


def test_make_segmenter_specs():
    from mgnav.perception import make_segmenter

    assert make_segmenter("none") is None
    gt = make_segmenter("gt", categories=CATEGORIES)
    perfect = make_segmenter("gt-perfect", categories=CATEGORIES)
    assert gt.profile == RealismProfile() and perfect.profile == RealismProfile.perfect() and gt.name != perfect.name
    with pytest.raises(ConfigError, match="instance -> category"):
        make_segmenter("gt")
    with pytest.raises(ConfigError, match="owlv2:FOLDER,sam:FOLDER"):
        make_segmenter("owlv2:/somewhere")
    with pytest.raises(ConfigError, match="expected one of"):
        make_segmenter("grounded-sam")
