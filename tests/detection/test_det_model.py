import pytest
import torch

from vinescout.detection.errors import ModelError
from vinescout.detection.model import RawSSD, build_model, count_macs, count_params


def test_backbone_sees_240x320():
    model = build_model().eval()
    seen = []
    h = model.backbone.register_forward_hook(lambda m, inp, out: seen.append(tuple(inp[0].shape[-2:])))
    with torch.no_grad():
        model([torch.rand(3, 480, 640)])  # a 4:3 camera frame of another size
    model.train()
    tgt = {"boxes": torch.tensor([[10.0, 10.0, 50.0, 60.0]]), "labels": torch.tensor([1])}
    model([torch.rand(3, 300, 400), torch.rand(3, 300, 400)], [tgt, tgt])  # BatchNorm needs 2 in training
    h.remove()
    assert seen == [(240, 320), (240, 320)]  # (H, W) of every batch


def test_param_counts_match_torchvision():
    assert count_params(build_model(num_classes=3)) == 2_234_240
    assert count_params(build_model(num_classes=90, input_wh=(320, 320))) == 3_440_060


def test_macs():
    assert abs(count_macs(build_model(), (320, 240)) - 310e6) / 310e6 < 0.01
    assert abs(count_macs(build_model(num_classes=90, input_wh=(320, 320)), (320, 320)) - 583e6) / 583e6 < 0.01


def test_pretrained_checkpoint_reinitialises_class_head(tmp_path):
    from torchvision.models.detection import ssdlite320_mobilenet_v3_large

    torch.manual_seed(1)
    coco = ssdlite320_mobilenet_v3_large(weights=None, weights_backbone=None, num_classes=91)
    ck = tmp_path / "ssdlite_coco.pth"
    torch.save(coco.state_dict(), ck)
    m = build_model(pretrained=ck)
    sd, ref = m.state_dict(), coco.state_dict()
    bk = [k for k in ref if k.startswith("backbone.") or k.startswith("head.regression_head.")]
    assert bk and all(torch.equal(sd[k], ref[k]) for k in bk)
    out = m.head.classification_head.module_list[0][1].out_channels
    assert out == 6 * 4  # 6 anchors per cell x (3 classes + background)
    assert m.transform.fixed_size == (320, 240)


def test_bad_checkpoint_names_file(tmp_path):
    bad = tmp_path / "junk.pth"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="junk.pth"):
        build_model(pretrained=bad)
    with pytest.raises(ModelError, match="checkpoint not found: .*nope.pth"):
        build_model(pretrained=tmp_path / "nope.pth")
    other = tmp_path / "other.pth"
    torch.save({"conv.weight": torch.zeros(1)}, other)
    with pytest.raises(ModelError, match="other.pth: not a torchvision SSDLite-MobileNetV3 COCO checkpoint"):
        build_model(pretrained=other)


def test_raw_model_output_shapes():
    raw = RawSSD(build_model()).eval()
    with torch.no_grad():
        reg, logits = raw(torch.rand(1, 3, 240, 320))
    assert reg.shape == (1, 2454, 4) and logits.shape == (1, 2454, 4)


def test_raw_head_flattening_equals_torchvisions_head(random_model):
    """RawSSD flattens each level with one permute + reshape; torchvision's head uses
    view/permute/reshape. The element order must be identical (anchors depend on it)."""
    raw = RawSSD(random_model).eval()
    x = torch.rand(2, 3, 240, 320, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        reg, cls = raw(x)
        ref = random_model.head(list(random_model.backbone((x - raw.mean) / raw.std).values()))
    assert torch.equal(reg, ref["bbox_regression"]) and torch.equal(cls, ref["cls_logits"])
