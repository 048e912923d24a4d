"""SSDLite-MobileNetV3-Large at a native 320x240 input, and its size/compute counts.

torchvision's builder fixes a 320x320 resize; we set the transform's ``fixed_size`` so the
backbone sees H=240, W=320 (the aspect of the drone camera) instead of a squashed image.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Sequence

import torch
from torch import nn

from vinescout.detection.classes import CLASSES, INPUT_WH
from vinescout.detection.errors import ModelError
from vinescout.detection.model_format import check_anchor_scales
from vinescout.detection.postprocess import ASPECT_RATIOS, NUM_MAPS, STANDARD_SCALES

COCO_NUM_CLASSES = 91  # torchvision's COCO label space, background included


def build_model(
    num_classes: int = len(CLASSES),
    input_wh: tuple[int, int] = INPUT_WH,
    pretrained: str | Path | None = None,
    anchor_scales: Sequence[float] | str = STANDARD_SCALES,
) -> nn.Module:
    """Build the detector for ``num_classes`` insect classes (+ background).

    ``pretrained``: a local torchvision SSDLite COCO checkpoint; its backbone and box
    regression head are kept and the class head is re-initialised for our classes.
    Nothing is ever downloaded. ``anchor_scales``: the default boxes' scales
    (:mod:`vinescout.detection.postprocess`); they change no weight's shape, so any
    checkpoint loads under any scales (its box regressions are then relative to anchors it
    was not trained with, until fine-tuned).
    """
    from torchvision.models.detection import ssdlite320_mobilenet_v3_large

    if pretrained is None:
        model = ssdlite320_mobilenet_v3_large(weights=None, weights_backbone=None, num_classes=num_classes + 1)
    else:
        model = ssdlite320_mobilenet_v3_large(weights=None, weights_backbone=None, num_classes=COCO_NUM_CLASSES)
        state = load_checkpoint_state(pretrained)
        try:
            model.load_state_dict(state)
        except RuntimeError as exc:
            first = str(exc).strip().splitlines()[0]
            raise ModelError(f"{pretrained}: not a torchvision SSDLite-MobileNetV3 COCO checkpoint ({first})") from None
        if num_classes + 1 != COCO_NUM_CLASSES:
            _reset_class_head(model, num_classes + 1, input_wh)
    set_input_size(model, input_wh)
    set_anchor_scales(model, anchor_scales)
    from vinescout.detection.loss import VinescoutSSD

    model.__class__ = VinescoutSSD  # same modules and weights; only the training loss differs
    return model


def set_input_size(model: nn.Module, input_wh: tuple[int, int]) -> None:
    """Make the model's own transform resize to W x H (GeneralizedRCNNTransform takes W, H)."""
    w, h = int(input_wh[0]), int(input_wh[1])
    model.transform.fixed_size = (w, h)
    model.transform.min_size = (min(w, h),)
    model.transform.max_size = max(w, h)


def set_anchor_scales(model: nn.Module, scales: Sequence[float] | str) -> None:
    """Give the model default boxes of these scales, or of a preset's (same count per cell, so the heads fit)."""
    from torchvision.models.detection.anchor_utils import DefaultBoxGenerator

    scales = check_anchor_scales(scales, "anchor scales")
    model.anchor_generator = DefaultBoxGenerator([list(ASPECT_RATIOS)] * NUM_MAPS, scales=list(scales))


def anchor_scales(model: nn.Module) -> tuple[float, ...]:
    """The default boxes' scales a (torchvision SSD) model uses."""
    return tuple(float(v) for v in model.anchor_generator.scales)


def load_torch_file(path: str | Path, map_location: str = "cpu") -> object:
    """``torch.load`` that never runs code from the file.

    A ``.pt`` file is a pickle, and an unrestricted unpickler executes whatever callables
    it names. ``weights_only=True`` restricts it to tensors and plain containers, which is
    all a vinescout checkpoint holds; anything else is refused with a :class:`ModelError`.
    """
    import pickle

    path = Path(path)
    if not path.is_file():
        raise ModelError(f"checkpoint not found: {path}" + (" (a folder; name its model.pt)" if path.is_dir() else ""))
    with path.open("rb") as f:
        head = f.read(4)
    if not (head.startswith(b"PK\x03\x04") or head.startswith(b"\x80")):  # torch's zip format, or a legacy pickle
        raise ModelError(f"{path}: not a torch checkpoint (neither torch's zip format nor a pickle); expected a "
                         "model.pt or last.pt written by `vinescout detect train`"
                         + (" (an .onnx model is for prediction and evaluation, not training)" if path.suffix == ".onnx" else ""))
    try:
        return torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as exc:
        first = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
        raise ModelError(
            f"{path}: refused to load: the file holds Python objects other than tensors and plain "
            f"data, which could run code when unpickled ({first}). Only weights-only checkpoints "
            "(as `vinescout detect train` writes) are accepted."
        ) from None
    except Exception as exc:
        raise ModelError(f"{path}: not a readable torch checkpoint ({type(exc).__name__}: {exc})") from None


def load_checkpoint_state(path: str | Path) -> dict[str, torch.Tensor]:
    """Read a state dict from a local file (plain, or inside a training checkpoint's "model")."""
    obj = load_torch_file(path)
    if isinstance(obj, dict) and "model" in obj and isinstance(obj["model"], dict):
        obj = obj["model"]
    if not isinstance(obj, dict):
        raise ModelError(f"{path}: expected a state dict, got {type(obj).__name__}")
    return obj


def _reset_class_head(model: nn.Module, num_labels: int, input_wh: tuple[int, int]) -> None:
    from torchvision.models.detection import _utils as det_utils
    from torchvision.models.detection.ssdlite import SSDLiteClassificationHead

    w, h = input_wh
    in_channels = det_utils.retrieve_out_channels(model.backbone, (h, w))
    num_anchors = model.anchor_generator.num_anchors_per_location()
    norm_layer = functools.partial(nn.BatchNorm2d, eps=0.001, momentum=0.03)
    model.head.classification_head = SSDLiteClassificationHead(in_channels, num_anchors, num_labels, norm_layer)


class RawSSD(nn.Module):
    """Backbone + head only: image in [0, 1] (N, 3, H, W) -> (box regressions, class logits).

    This is the part that runs on the accelerator; anchors, decoding and NMS live in
    :mod:`vinescout.detection.postprocess` (numpy), as the paper's deployment needed.
    """

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.backbone = model.backbone
        self.head = model.head
        t = model.transform
        self.register_buffer("mean", torch.tensor(t.image_mean).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(t.image_std).view(1, 3, 1, 1), persistent=False)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        feats = list(self.backbone((x - self.mean) / self.std).values())
        return (_head_outputs(self.head.regression_head, feats), _head_outputs(self.head.classification_head, feats))


def _head_outputs(head: nn.Module, feats: list[torch.Tensor]) -> torch.Tensor:
    """torchvision's ``SSDScoringHead`` output, (N, sum(H*W*A), K), with one permute and one
    reshape per level instead of its view/permute/reshape: (N, A*K, H, W) -> (N, H, W, A*K)
    -> (N, H*W*A, K) orders the elements identically (a test checks), and the exported
    graph has a third fewer shape nodes."""
    k = head.num_columns
    outs = []
    for module, f in zip(head.module_list, feats):
        y = module(f)
        outs.append(y.permute(0, 2, 3, 1).reshape(y.shape[0], -1, k))
    return torch.cat(outs, dim=1)


def count_params(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def count_macs(model: nn.Module, input_wh: tuple[int, int] = INPUT_WH) -> int:
    """Multiply-accumulates of backbone + head for one image (FLOPs / 2)."""
    from torch.utils.flop_counter import FlopCounterMode

    raw = RawSSD(model).eval()
    w, h = input_wh
    with torch.no_grad(), FlopCounterMode(display=False) as counter:
        raw(torch.zeros(1, 3, h, w))
    return int(counter.get_total_flops() // 2)


def model_info(input_wh: tuple[int, int] = INPUT_WH, num_classes: int = len(CLASSES)) -> dict:
    """The ``detect info`` contract: our configuration and torchvision's COCO reference."""
    ours = build_model(num_classes, input_wh)
    coco = build_model(COCO_NUM_CLASSES - 1, (320, 320))
    return {
        "params": count_params(ours),
        "macs": count_macs(ours, input_wh),
        "input_wh": [int(input_wh[0]), int(input_wh[1])],
        "num_classes": int(num_classes),
        "coco_reference": {
            "params": count_params(coco),
            "macs": count_macs(coco, (320, 320)),
            "input_wh": [320, 320],
            "num_labels": COCO_NUM_CLASSES,  # torchvision's num_classes=91 (background included)
            "published": {"params": 3.44e6, "gflops": 0.58},
        },
    }
