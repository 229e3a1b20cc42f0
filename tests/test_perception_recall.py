from __future__ import annotations

import numpy as np
import torch

from mgnav.perception import ClassicalEncoder, GroundTruthSegmenter, RealismProfile, load_encoder
from mgnav.lab.recall import Queries, SceneResult, correct_nodes, scene_recall
from mgnav.smg import SmgConfig

torch.set_num_threads(1)


def test_correct_nodes_by_region_with_nearest_fallback():
    nodes = np.array([[0, 0, 0], [1, 0, 0], [3, 0, 0]], float)
    cams = np.array([[0.2, 0, 0], [0.5, 0, 0.1], [2.0, 0, 0]], float)
    ok = correct_nodes(nodes, cams, radius=0.55)
    assert ok[0].tolist() == [True, False, False]
    assert ok[1].tolist() == [True, True, False]  # inside two regions: either is right
    assert ok[2].tolist() == [False, False, True] or ok[2].tolist() == [False, True, False]  # none: the nearest
    assert ok[2].sum() == 1


class _CorridorTour:
    """Frames along a corridor; each metre has its own wall colour and one object of its own category."""

    def __init__(self, n: int = 24):
        self.positions = np.stack([np.arange(n) * 0.25, np.zeros(n), np.zeros(n)], 1)
        self.rotations = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
        self._images = []
        self._ids = []
        palette = np.random.default_rng(0).integers(0, 256, (n, 3))
        for i in range(n):
            img = np.zeros((48, 48, 3), np.uint8)
            img[:] = palette[i // 4]
            ids = np.full((48, 48), -1, np.int32)
            ids[10:30, 10 + i % 4 : 30 + i % 4] = i // 4
            img[ids >= 0] = 255 - palette[i // 4]
            self._images.append(img)
            self._ids.append(ids)

    def __len__(self):
        return len(self._images)

    def rgb(self, i):
        return self._images[i]

    def instance(self, i):
        return self._ids[i]


def test_scene_recall_counts_hits_per_encoder_mode_and_query_set(tmp_path):
    tour = _CorridorTour()
    queries = Queries(rgb=np.stack(tour._images[1::2]), instance=np.stack(tour._ids[1::2]),
                      positions=tour.positions[1::2], yaws=np.zeros(12))  # fmt: skip
    seg = GroundTruthSegmenter(np.arange(6), RealismProfile.perfect(), num_categories=6)
    encoders = [ClassicalEncoder(), load_encoder("random-compact", device="cpu")]
    cfg = SmgConfig(spacing=1.0, radius=0.6)
    res = scene_recall(tour, {"observation": queries}, encoders, seg, cfg, cache_dir=tmp_path)
    for enc in encoders:
        for mode in ("hybrid", "keyframe", "object"):
            assert res.totals[(enc.name, mode, "observation")] == 12
    # colour identifies the metre exactly: the classical descriptor finds the right region
    assert res.recall((encoders[0].name, "keyframe", "observation")) >= 0.9
    total = SceneResult()
    total.add(res)
    total.add(res)
    key = (encoders[0].name, "hybrid", "observation")
    assert total.totals[key] == 24 and total.recall(key) == res.recall(key)


def test_relit_queries_change_only_their_pixels_each_under_its_own_light():
    from mgnav.lab.recall import relit
    from mgnav.sim.profile import HARD

    tour = _CorridorTour()
    queries = Queries(rgb=np.stack(tour._images[:6]), instance=np.stack(tour._ids[:6]),
                      positions=tour.positions[:6], yaws=np.zeros(6))
    lit = relit(queries, HARD.lighting, np.random.default_rng(0), 6)
    assert lit.rgb.shape == queries.rgb.shape and lit.rgb.dtype == np.uint8
    assert np.array_equal(lit.positions, queries.positions) and np.array_equal(lit.instance, queries.instance)
    ratio = lit.rgb.reshape(6, -1).astype(float).mean(1) / np.maximum(queries.rgb.reshape(6, -1).mean(1), 1)
    assert not np.allclose(lit.rgb, queries.rgb) and np.ptp(ratio) > 0.05  # each its own exposure
