"""The OWLv2 + SAM segmenter's data flow, on tiny random models saved and reloaded from disk."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from mgnav.errors import CheckpointError
from mgnav.perception.open_vocab import OpenVocabSegmenter, box_nms

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def tiny_folders(tmp_path_factory):
    from transformers import (
        CLIPTokenizer, Owlv2Config, Owlv2ForObjectDetection, Owlv2ImageProcessor, Owlv2Processor, SamConfig,
        SamImageProcessor, SamMaskDecoderConfig, SamModel, SamProcessor, SamPromptEncoderConfig, SamVisionConfig,
    )  # fmt: skip

    root = tmp_path_factory.mktemp("openvocab")
    vocab = {"<|startoftext|>": 0, "<|endoftext|>": 1}
    for c in "abcdefghijklmnopqrstuvwxyz":  # a character-level vocabulary: enough for category names
        vocab[c] = len(vocab)
        vocab[c + "</w>"] = len(vocab)
    (root / "vocab.json").write_text(json.dumps(vocab))
    (root / "merges.txt").write_text("#version: 0.2\n")
    tok = CLIPTokenizer(str(root / "vocab.json"), str(root / "merges.txt"))
    torch.manual_seed(0)
    owl = Owlv2ForObjectDetection(Owlv2Config(
        text_config=dict(vocab_size=len(vocab), hidden_size=16, intermediate_size=32, num_hidden_layers=1,
                         num_attention_heads=2, max_position_embeddings=32, bos_token_id=0, eos_token_id=1, pad_token_id=1),
        vision_config=dict(hidden_size=16, intermediate_size=32, num_hidden_layers=1, num_attention_heads=2,
                           image_size=64, patch_size=16),
        projection_dim=16,
    ))  # fmt: skip
    owl.save_pretrained(root / "owl")
    Owlv2Processor(image_processor=Owlv2ImageProcessor(size={"height": 64, "width": 64}), tokenizer=tok).save_pretrained(root / "owl")
    sam = SamModel(SamConfig(
        vision_config=SamVisionConfig(hidden_size=32, num_hidden_layers=1, num_attention_heads=2, image_size=64, patch_size=16,
                                      output_channels=16, global_attn_indexes=[0], mlp_dim=64, window_size=0, num_pos_feats=8),
        prompt_encoder_config=SamPromptEncoderConfig(hidden_size=16, image_size=64, patch_size=16, mask_input_channels=4),
        mask_decoder_config=SamMaskDecoderConfig(hidden_size=16, num_hidden_layers=1, num_attention_heads=2, mlp_dim=32,
                                                 iou_head_hidden_dim=16),
    ))  # fmt: skip
    sam.save_pretrained(root / "sam")
    SamProcessor(image_processor=SamImageProcessor(size={"longest_edge": 64}, pad_size={"height": 64, "width": 64})).save_pretrained(root / "sam")
    return root / "owl", root / "sam"


def test_open_vocab_segmenter_runs_end_to_end(tiny_folders):
    owl, sam = tiny_folders
    seg = OpenVocabSegmenter(owl, sam, ["chair", "coffee_table", "bed"], box_threshold=0.0, max_instances=5, device="cpu")
    rgb = np.random.default_rng(0).integers(0, 256, (48, 64, 3), dtype=np.uint8)
    boxes, labels, scores = seg.detect(rgb)
    assert 1 <= len(boxes) <= 5 and boxes.shape[1] == 4
    assert (boxes[:, 2] <= 64).all() and (boxes[:, 3] <= 48).all() and (boxes[:, :2] >= 0).all()
    assert set(labels.tolist()) <= {0, 1, 2} and (np.diff(scores) <= 1e-6).all()  # best first
    instances = seg.segment(rgb, instance_ids=None)
    for inst in instances:
        assert inst.mask.shape == (48, 64) and inst.mask.dtype == bool and inst.mask.any()
        assert inst.category in (0, 1, 2) and 0.0 <= inst.score <= 1.0
    strict = OpenVocabSegmenter(owl, sam, ["chair"], box_threshold=1.0, device="cpu")
    assert strict.segment(rgb) == []  # sigmoid scores never reach 1: nothing passes


def test_open_vocab_segmenter_names_missing_folders(tmp_path, tiny_folders):
    with pytest.raises(CheckpointError, match="OWLv2 folder"):
        OpenVocabSegmenter(tmp_path / "none", tiny_folders[1], ["chair"])
    with pytest.raises(CheckpointError, match="SAM folder"):
        OpenVocabSegmenter(tiny_folders[0], tmp_path, ["chair"])


def test_nms_keeps_the_best_of_overlapping_boxes():
    boxes = np.array([[0, 0, 10, 10], [1, 1, 10, 10], [20, 20, 30, 30]], np.float32)
    keep = box_nms(boxes, np.array([0.5, 0.9, 0.3]), iou=0.5)
    assert keep.tolist() == [1, 2]
