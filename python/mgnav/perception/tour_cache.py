"""Per-frame embeddings of a tour, cached on disk.

Building a graph with another spacing `d` or radius `r` must not re-encode the tour: the CLS embeddings and
the object rows depend only on the tour's images, the encoder and the segmenter, so they are stored under a
key made of exactly those (tour content hash + encoder name + segmenter name + object mixing weight).
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
from tqdm import tqdm

from mgnav.errors import InvalidInputError
from mgnav.faults import point
from mgnav.io_utils import NpzError, atomic_write, clean_stale_temps, read_npz
from mgnav.perception.encoder import Encoder
from mgnav.perception.objects import ObjectEmbedder
from mgnav.perception.segment import Segmenter

CACHE_VERSION = 1


class TourLike(Protocol):
    """What `embed_tour` reads of a tour (mgnav.sim.Tour and posed image folders provide it)."""

    positions: np.ndarray  # (T, 3)
    rotations: np.ndarray  # (T, 4)

    def __len__(self) -> int: ...
    def rgb(self, i: int) -> np.ndarray: ...  # uint8 (H, W, 3)


@dataclass(frozen=True)
class TourEmbeddings:
    cls: np.ndarray  # (T, C) float32, unit rows
    object_frame: np.ndarray  # (K,) int32: the frame each object row was seen in
    object_category: np.ndarray  # (K,) int32
    object_embedding: np.ndarray  # (K, C) float32, unit rows
    object_score: np.ndarray  # (K,) float32 segmenter confidence

    def save(self, path: str | os.PathLike, key: str) -> Path:
        arrays = {k: getattr(self, k) for k in self.__dataclass_fields__}

        def write(tmp: Path) -> None:
            with open(tmp, "wb") as f:  # a file object, so numpy does not append ".npz" to the temp name
                np.savez(f, key=np.array(key), version=CACHE_VERSION, **arrays)
            point("cache.publish", Path(path).name)  # fault tests: the entry is written, not yet published

        return atomic_write(path, write)

    @classmethod
    def load(cls, path: str | os.PathLike, key: str) -> TourEmbeddings | None:
        """The cached embeddings, or None when the file is absent, unreadable or made under another key."""
        fields = tuple(cls.__dataclass_fields__)
        try:
            data = read_npz(path, ("version", "key", *fields))
        except NpzError:  # absent, truncated or damaged: the entry is recomputed and written again
            return None
        try:
            if int(data["version"]) != CACHE_VERSION or str(data["key"]) != key:
                return None
        except (TypeError, ValueError):
            return None
        entry = cls(**{k: data[k] for k in fields})
        return entry if entry._consistent() else None

    def _consistent(self) -> bool:
        """Shapes that agree with each other (a damaged entry is recomputed, never used)."""
        k = len(self.object_frame)
        return (self.cls.ndim == 2 and self.object_embedding.ndim == 2 and self.object_frame.ndim == 1
                and len(self.object_category) == k and len(self.object_score) == k and len(self.object_embedding) == k
                and (k == 0 or self.object_embedding.shape[1] == self.cls.shape[1])
                and bool(np.all(np.isfinite(self.cls))) and bool(np.all(np.isfinite(self.object_embedding))))


def tour_content_hash(tour: TourLike) -> str:
    """A tour's own `content_hash()` when it has one (cheap for generated tours), else a hash of its poses
    and every image."""
    own = getattr(tour, "content_hash", None)
    if own is not None:
        return str(own() if callable(own) else own)
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(tour.positions, np.float32).tobytes())
    h.update(np.ascontiguousarray(tour.rotations, np.float32).tobytes())
    for i in range(len(tour)):
        h.update(np.ascontiguousarray(tour.rgb(i)).tobytes())
    return h.hexdigest()


def cache_key(tour: TourLike, encoder: Encoder, segmenter: Segmenter | None, cls_weight: float) -> str:
    seg = "none" if segmenter is None else segmenter.name
    return f"v{CACHE_VERSION}|{tour_content_hash(tour)}|{encoder.name}|{seg}|w{cls_weight:g}"


def embed_tour(
    tour: TourLike,
    encoder: Encoder,
    segmenter: Segmenter | None = None,
    cache_dir: str | os.PathLike | None = None,
    *,
    cls_weight: float = 0.5,
    batch_size: int = 32,
    progress: bool = False,
) -> TourEmbeddings:
    """CLS embedding of every frame and the object rows of every frame's instances, from cache when present."""
    n = len(tour)
    if n == 0:
        raise InvalidInputError("tour: has no frames")
    path = key = None
    if cache_dir is not None:
        key = cache_key(tour, encoder, segmenter, cls_weight)
        clean_stale_temps(cache_dir)  # temp files of killed writers, hours old
        path = Path(cache_dir) / f"tour-{hashlib.sha256(key.encode()).hexdigest()[:24]}.npz"
        cached = TourEmbeddings.load(path, key)
        if cached is not None:
            return cached
    embedder = ObjectEmbedder(encoder, cls_weight=cls_weight) if segmenter is not None else None
    instance_of = getattr(tour, "instance", None)
    cls_rows: list[np.ndarray] = []
    frames, cats, embs, scores = [], [], [], []
    bar = tqdm(total=n, desc="embedding tour", unit="frame", disable=not progress)
    for start in range(0, n, batch_size):
        idx = range(start, min(n, start + batch_size))
        images = np.stack([np.asarray(tour.rgb(i)) for i in idx])
        encoded = encoder.encode(images)
        cls_rows.append(encoded.cls)
        if embedder is not None:
            for j, i in enumerate(idx):
                ids = instance_of(i) if callable(instance_of) else None
                instances = segmenter.segment(images[j], ids)
                c, e = embedder.embed(images[j], instances, patches=encoded.patches[j])
                frames.append(np.full(len(c), i, np.int32))
                cats.append(c)
                embs.append(e)
                scores.append(np.array([inst.score for inst in instances], np.float32))
        bar.update(len(idx))
    bar.close()
    result = TourEmbeddings(
        cls=np.concatenate(cls_rows).astype(np.float32),
        object_frame=_cat(frames, np.int32),
        object_category=_cat(cats, np.int32),
        object_embedding=np.concatenate(embs).astype(np.float32) if embs else np.zeros((0, encoder.dim), np.float32),
        object_score=_cat(scores, np.float32),
    )
    if path is not None:
        result.save(path, key)
    return result


def _cat(parts: Sequence[np.ndarray], dtype) -> np.ndarray:
    return np.concatenate(parts).astype(dtype) if parts else np.zeros(0, dtype)
