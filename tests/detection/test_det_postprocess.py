import numpy as np
import torch

from vinescout.detection.postprocess import (
    default_boxes,
    feature_map_sizes,
    nms,
    postprocess,
)


def test_anchors_equal_torchvision(random_model):
    from torchvision.models.detection.image_list import ImageList

    x = torch.rand(1, 3, 240, 320)
    with torch.no_grad():
        feats = list(random_model.backbone(x).values())
    ref = random_model.anchor_generator(ImageList(x, [(240, 320)]), feats)[0].numpy()
    assert [tuple(f.shape[-2:]) for f in feats] == feature_map_sizes((240, 320))
    np.testing.assert_allclose(default_boxes((240, 320)), ref, atol=1e-4)
    assert len(ref) == 2454


def test_numpy_postprocess_equals_torchvision(random_model):
    from vinescout.detection.model import RawSSD

    torch.manual_seed(3)
    x = torch.rand(1, 3, 240, 320)
    with torch.no_grad():
        reg, logits = RawSSD(random_model)(x)
        ref = random_model([x[0]])[0]
    b, s, l = postprocess(reg[0].numpy(), logits[0].numpy(), default_boxes((240, 320)), (240, 320))
    assert len(b) == len(ref["boxes"]) > 0
    np.testing.assert_allclose(b, ref["boxes"].numpy(), atol=1e-3)
    np.testing.assert_allclose(s, ref["scores"].numpy(), atol=1e-6)
    np.testing.assert_array_equal(l + 1, ref["labels"].numpy())


def test_nms_matches_torchvision():
    from torchvision.ops import nms as tv_nms

    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 200, (300, 2))
    boxes = np.hstack([xy, xy + rng.uniform(5, 60, (300, 2))]).astype(np.float32)
    scores = rng.random(300).astype(np.float32)
    ref = tv_nms(torch.from_numpy(boxes), torch.from_numpy(scores), 0.55).numpy()
    np.testing.assert_array_equal(nms(boxes, scores, 0.55), ref)


def test_nms_keeps_degenerate_boxes_as_torchvision_does():
    """Boxes clipped to zero area at the image edge: their IoU is 0 / 0; torchvision's nms
    suppresses nothing on it, and neither may ours (nor warn)."""
    import warnings

    from torchvision.ops import nms as tv_nms

    boxes = np.array([[0, 10, 0, 30], [0, 12, 0, 28], [5, 5, 40, 40], [0, 0, 0, 0], [6, 6, 40, 41]], np.float32)
    scores = np.array([0.9, 0.8, 0.7, 0.6, 0.5], np.float32)
    ref = tv_nms(torch.from_numpy(boxes), torch.from_numpy(scores), 0.55).numpy()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = nms(boxes, scores, 0.55)
    np.testing.assert_array_equal(got, ref)
    assert 1 in got and 4 not in got
