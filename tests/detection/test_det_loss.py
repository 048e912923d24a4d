"""The training loss: torchvision's SSD loss where every image has a box, and beetle-free
images count (torchvision's keeps 0 negatives for them)."""

from __future__ import annotations

import math

import pytest

torch = pytest.importorskip("torch")
from torchvision.models.detection.ssd import SSD  # noqa: E402

from vinescout.detection.loss import VinescoutSSD, ssd_loss  # noqa: E402
from vinescout.detection.model import build_model  # noqa: E402


def _batch(model, boxes_per_image: list[int], seed: int = 0):
    """Images, targets and the head outputs / anchors / matches the model's forward makes."""
    g = torch.Generator().manual_seed(seed)
    images = [torch.rand(3, 240, 320, generator=g) for _ in boxes_per_image]
    targets = []
    for n in boxes_per_image:
        xy = torch.rand(n, 2, generator=g) * torch.tensor([250.0, 170.0])
        wh = 30 + torch.rand(n, 2, generator=g) * 40
        targets.append({"boxes": torch.cat([xy, xy + wh], 1), "labels": torch.randint(1, 4, (n,), generator=g)})
    model.train()
    imgs, tgts = model.transform(images, targets)
    feats = list(model.backbone(imgs.tensors).values())
    head = model.head(feats)
    anchors = model.anchor_generator(imgs, feats)
    matched = []
    for anc, t in zip(anchors, tgts):
        if t["boxes"].numel() == 0:
            matched.append(torch.full((anc.size(0),), -1, dtype=torch.int64))
        else:
            from torchvision.ops import boxes as box_ops

            matched.append(model.proposal_matcher(box_ops.box_iou(t["boxes"], anc)))
    return tgts, head, anchors, matched


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    return build_model()


def test_build_model_trains_with_the_empty_image_loss(model):
    assert isinstance(model, VinescoutSSD) and isinstance(model, SSD)


def test_equals_torchvision_when_every_image_has_a_box(model):
    with torch.no_grad():
        args = _batch(model, [1, 3, 2])
        ours = ssd_loss(model, *args)
        ref = SSD.compute_loss(model, *args)
    for k in ("bbox_regression", "classification"):
        assert torch.allclose(ours[k], ref[k], rtol=1e-5, atol=1e-6), k


def test_an_empty_image_adds_hard_negatives(model):
    with torch.no_grad():
        tgts, head, anchors, matched = _batch(model, [2, 0, 3])
        ref = SSD.compute_loss(model, tgts, head, anchors, matched)
        ours = ssd_loss(model, tgts, head, anchors, matched)
        off = ssd_loss(model, tgts, head, anchors, matched, empty_negatives=False)
        # torchvision ignores the empty image entirely: switched off, ours is torchvision's
        assert torch.allclose(off["classification"], ref["classification"], rtol=1e-5)
        assert float(ours["classification"]) > float(ref["classification"])
        assert torch.allclose(ours["bbox_regression"], ref["bbox_regression"], rtol=1e-5)
        # the extra term is the empty image's hardest 3 x (mean positives) background anchors
        fg = [int((m >= 0).sum()) for m in matched]
        k = math.ceil(model.neg_to_pos_ratio * (fg[0] + fg[2]) / 2)  # ranks 0 .. below 3 x mean
        logits = head["cls_logits"][1]
        ce = torch.nn.functional.cross_entropy(logits, torch.zeros(logits.shape[0], dtype=torch.int64), reduction="none")
        extra = ce.sort(descending=True).values[:k].sum() / (fg[0] + fg[2])
        assert float(ours["classification"] - ref["classification"]) == pytest.approx(float(extra), rel=1e-4)


def test_empty_image_gradient_reaches_the_class_head(model):
    """The point of the change: training on a beetle-free image moves the weights."""
    tgts, head, anchors, matched = _batch(model, [0, 0], seed=1)
    loss = ssd_loss(model, tgts, head, anchors, matched)
    assert float(loss["classification"].detach()) > 0
    model.zero_grad()
    loss["classification"].backward()
    grads = [p.grad for p in model.head.classification_head.parameters() if p.grad is not None]
    assert grads and any(float(g.abs().sum()) > 0 for g in grads)
    model.zero_grad()
