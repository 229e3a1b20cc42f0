"""Open-vocabulary segmentation from local weights: OWLv2 boxes for the category names, then SAM masks
prompted by those boxes (the Grounded-SAM recipe of the paper, with OWLv2 as the text-to-box detector).

Both models load with `from_pretrained` from folders a user downloaded once (e.g. snapshots of
google/owlv2-base-patch16-ensemble and facebook/sam-vit-base); nothing is fetched at run time.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from mgnav.errors import CheckpointError, ConfigError
from mgnav.perception.images import as_image, resolve_device
from mgnav.perception.segment import Instance


def _folder(path: str | os.PathLike, what: str) -> Path:
    path = Path(path)
    if not (path / "config.json").is_file():
        raise CheckpointError(f"{what} folder {str(path)!r} has no config.json (expected a save_pretrained folder)")
    return path


def box_nms(boxes: np.ndarray, scores: np.ndarray, iou: float) -> np.ndarray:
    """Indices kept by greedy non-maximum suppression over (x0, y0, x1, y1) boxes, best first."""
    order = np.argsort(-scores)
    area = (boxes[:, 2] - boxes[:, 0]).clip(0) * (boxes[:, 3] - boxes[:, 1]).clip(0)
    keep = []
    while len(order):
        i, rest = order[0], order[1:]
        keep.append(i)
        x0 = np.maximum(boxes[i, 0], boxes[rest, 0])
        y0 = np.maximum(boxes[i, 1], boxes[rest, 1])
        x1 = np.minimum(boxes[i, 2], boxes[rest, 2])
        y1 = np.minimum(boxes[i, 3], boxes[rest, 3])
        inter = (x1 - x0).clip(0) * (y1 - y0).clip(0)
        order = rest[inter / np.maximum(area[i] + area[rest] - inter, 1e-9) <= iou]
    return np.array(keep, np.int64)


class OpenVocabSegmenter:
    """OWLv2 + SAM. `category_names[i]` is the text of category id `i` (default: mgnav.sim.CATEGORIES)."""

    def __init__(
        self,
        detector_dir: str | os.PathLike,
        sam_dir: str | os.PathLike,
        category_names: Sequence[str] | None = None,
        *,
        box_threshold: float = 0.2,
        nms_iou: float = 0.5,
        max_instances: int = 20,
        prompt: str = "a photo of a {}",
        device: str | torch.device | None = None,
    ) -> None:
        from transformers import Owlv2ForObjectDetection, Owlv2Processor, SamModel, SamProcessor

        if category_names is None:
            from mgnav.sim.categories import CATEGORIES

            category_names = CATEGORIES
        if not category_names:
            raise ConfigError("category_names: at least one category is needed")
        if not 0.0 <= box_threshold <= 1.0 or not 0.0 < nms_iou <= 1.0 or max_instances < 1:
            raise ConfigError(f"box_threshold={box_threshold}, nms_iou={nms_iou}, max_instances={max_instances} out of range")
        det_dir, sam_path = _folder(detector_dir, "OWLv2"), _folder(sam_dir, "SAM")
        self.device = resolve_device(device)
        try:
            self.det_processor = Owlv2Processor.from_pretrained(det_dir, local_files_only=True)
            self.detector = Owlv2ForObjectDetection.from_pretrained(det_dir, local_files_only=True).to(self.device).eval()
            self.sam_processor = SamProcessor.from_pretrained(sam_path, local_files_only=True)
            self.sam = SamModel.from_pretrained(sam_path, local_files_only=True).to(self.device).eval()
        except (OSError, ValueError, KeyError) as exc:
            raise CheckpointError(f"cannot load OWLv2 from {str(det_dir)!r} / SAM from {str(sam_path)!r}: {exc}") from exc
        self.queries = [prompt.format(name.replace("_", " ")) for name in category_names]
        self.box_threshold, self.nms_iou, self.max_instances = box_threshold, nms_iou, max_instances
        self.name = f"owlv2+sam:{det_dir.name}+{sam_path.name}-t{box_threshold:g}"

    @torch.inference_mode()
    def detect(self, rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Boxes (K, 4) x0 y0 x1 y1 in pixels, categories (K,), scores (K,) after threshold and NMS."""
        rgb = as_image(rgb)
        h, w = rgb.shape[:2]
        inputs = self.det_processor(text=[self.queries], images=rgb, return_tensors="pt", padding=True, truncation=True)
        out = self.detector(**{k: v.to(self.device) for k, v in inputs.items()})
        probs = out.logits[0].sigmoid()  # (patches, queries)
        scores, labels = probs.max(dim=-1)
        keep = scores >= self.box_threshold
        cx, cy, bw, bh = out.pred_boxes[0][keep].float().cpu().numpy().T
        side = max(h, w)  # OWLv2 pads the image to a square at the bottom and right before resizing
        boxes = np.stack([(cx - bw / 2) * side, (cy - bh / 2) * side, (cx + bw / 2) * side, (cy + bh / 2) * side], -1)
        boxes = boxes.reshape(-1, 4).clip(0, [w, h, w, h])
        scores, labels = scores[keep].cpu().numpy(), labels[keep].cpu().numpy()
        valid = (boxes[:, 2] - boxes[:, 0] >= 1) & (boxes[:, 3] - boxes[:, 1] >= 1)
        boxes, scores, labels = boxes[valid], scores[valid], labels[valid]
        order = box_nms(boxes, scores, self.nms_iou)[: self.max_instances]
        return boxes[order].astype(np.float32), labels[order].astype(np.int64), scores[order].astype(np.float32)

    @torch.inference_mode()
    def segment(self, rgb: np.ndarray, instance_ids: np.ndarray | None = None) -> list[Instance]:
        rgb = as_image(rgb)
        boxes, labels, scores = self.detect(rgb)
        if not len(boxes):
            return []
        inputs = self.sam_processor(images=rgb, input_boxes=[boxes.tolist()], return_tensors="pt")
        out = self.sam(**{k: v.to(self.device) for k, v in inputs.items()}, multimask_output=False)
        masks = self.sam_processor.image_processor.post_process_masks(
            out.pred_masks.cpu(), inputs["original_sizes"], inputs["reshaped_input_sizes"]
        )[0][:, 0].numpy()
        return [
            Instance(mask=m.astype(bool), category=int(c), score=float(s))
            for m, c, s in zip(masks, labels, scores)
            if m.any()
        ]
