"""SSD training loss whose hard-negative mining also learns from beetle-free images.

torchvision's ``SSD.compute_loss`` keeps, per image, the ``neg_to_pos_ratio`` (3) x
positives hardest background anchors. An image with no box has 0 positives, so it keeps
0 negatives and adds nothing to the loss: the beetle-free frames of a data set (the
negatives that should teach "a leaf, a stone, a flower is not a beetle") are silently
wasted. Here an empty image keeps as many hard negatives as an annotated image of the
same batch does on average, so it weighs like a typical image. With at least one box in
every image the loss equals torchvision's (a test checks).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor
from torchvision.models.detection.ssd import SSD


def ssd_loss(
    model: SSD,
    targets: list[dict[str, Tensor]],
    head_outputs: dict[str, Tensor],
    anchors: list[Tensor],
    matched_idxs: list[Tensor],
    *,
    empty_negatives: bool = True,
) -> dict[str, Tensor]:
    """Smooth-L1 box loss on matched anchors + cross-entropy on positives and hard negatives,
    both divided by the batch's number of matched anchors (as torchvision does)."""
    regression = head_outputs["bbox_regression"]
    logits = head_outputs["cls_logits"]
    n_img, n_anchor, n_cls = logits.shape
    cls_target = torch.zeros((n_img, n_anchor), dtype=torch.int64, device=logits.device)
    box_losses = []
    for i, (target, matched) in enumerate(zip(targets, matched_idxs)):
        fg = torch.where(matched >= 0)[0]
        gt = matched[fg]
        encoded = model.box_coder.encode_single(target["boxes"][gt], anchors[i][fg])
        box_losses.append(F.smooth_l1_loss(regression[i, fg], encoded, reduction="sum"))
        cls_target[i, fg] = target["labels"][gt].to(torch.int64)
    ce = F.cross_entropy(logits.reshape(-1, n_cls), cls_target.reshape(-1), reduction="none").view(n_img, n_anchor)

    is_fg = cls_target > 0
    fg_per_image = is_fg.sum(1)
    n_negative = model.neg_to_pos_ratio * fg_per_image.to(ce.dtype)
    if empty_negatives:
        annotated = fg_per_image > 0
        typical = fg_per_image[annotated].to(ce.dtype).mean() if bool(annotated.any()) else ce.new_tensor(1.0)
        n_negative = torch.where(annotated, n_negative, model.neg_to_pos_ratio * typical)
    # rank each background anchor by its loss, hardest first; positives rank last
    background_loss = ce.masked_fill(is_fg, -float("inf"))
    rank = background_loss.argsort(1, descending=True).argsort(1)
    is_negative = rank < n_negative[:, None]
    n = max(1, int(fg_per_image.sum()))
    return {
        "bbox_regression": torch.stack(box_losses).sum() / n,
        "classification": (ce[is_fg].sum() + ce[is_negative].sum()) / n,
    }


class VinescoutSSD(SSD):
    """torchvision's SSD with :func:`ssd_loss` (``empty_negatives`` on). Same weights and
    inference; only training differs, so ``build_model`` swaps the class in place."""

    empty_negatives: bool = True

    def compute_loss(self, targets, head_outputs, anchors, matched_idxs):  # type: ignore[override]
        return ssd_loss(self, targets, head_outputs, anchors, matched_idxs, empty_negatives=self.empty_negatives)
