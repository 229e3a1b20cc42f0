"""Perception: image encoders (DINOv2 via timm or transformers, the compact default, a classical baseline),
segmenters (ground truth with a realism profile, open-vocabulary OWLv2 + SAM), object embeddings and the
on-disk cache of tour embeddings."""

from __future__ import annotations

from mgnav.perception.classical import ClassicalConfig, ClassicalEncoder
from mgnav.perception.compact import SHIPPED_WEIGHTS, load_compact, random_compact, read_vit, save_vit
from mgnav.perception.dinov2_checkpoint import load_official, official_to_timm, read_state_dict, timm_to_official
from mgnav.perception.encoder import Encoded, Encoder, TorchEncoder, l2_normalise
from mgnav.perception.hf_dinov2 import HfDinov2Encoder
from mgnav.perception.objects import ObjectEmbedder
from mgnav.perception.open_vocab import OpenVocabSegmenter
from mgnav.perception.registry import ENCODER_SPECS, SEGMENTER_SPECS, load_encoder, make_segmenter
from mgnav.perception.tour_cache import TourEmbeddings, embed_tour, tour_content_hash
from mgnav.perception.segment import GroundTruthSegmenter, Instance, RealismProfile, Segmenter
from mgnav.perception.vit import COMPACT_SPEC, DINOV2_SPECS, VitEncoder, VitSpec, build_vit

__all__ = [
    "COMPACT_SPEC",
    "DINOV2_SPECS",
    "ENCODER_SPECS",
    "SEGMENTER_SPECS",
    "SHIPPED_WEIGHTS",
    "ClassicalConfig",
    "ClassicalEncoder",
    "Encoded",
    "Encoder",
    "GroundTruthSegmenter",
    "HfDinov2Encoder",
    "Instance",
    "ObjectEmbedder",
    "OpenVocabSegmenter",
    "RealismProfile",
    "Segmenter",
    "TorchEncoder",
    "TourEmbeddings",
    "VitEncoder",
    "VitSpec",
    "build_vit",
    "embed_tour",
    "l2_normalise",
    "load_compact",
    "load_encoder",
    "load_official",
    "make_segmenter",
    "official_to_timm",
    "random_compact",
    "read_state_dict",
    "read_vit",
    "save_vit",
    "timm_to_official",
    "tour_content_hash",
]
