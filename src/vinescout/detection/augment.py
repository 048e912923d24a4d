"""Training augmentation with ``torchvision.transforms.v2`` (boxes follow the image) and the
torch dataset that feeds the model."""

from __future__ import annotations

from typing import Callable, Sequence

import torch
from torchvision import tv_tensors
from torchvision.transforms import v2

from vinescout.detection.classes import INPUT_WH
from vinescout.detection.datasets import Sample
from vinescout.detection.errors import DatasetError
from vinescout.detection.images import load_image


def train_transforms(input_wh: tuple[int, int] = INPUT_WH) -> v2.Compose:
    """Geometric + photometric augmentation, then the fixed network size.

    Beetles are seen from above in any orientation, so both flips are valid.
    """
    w, h = input_wh
    return v2.Compose([
        v2.RandomPhotometricDistort(p=0.5),
        v2.RandomApply([v2.RandomZoomOut(fill=127, side_range=(1.0, 2.0))], p=0.2),
        v2.RandomHorizontalFlip(0.5),
        v2.RandomVerticalFlip(0.5),
        v2.Resize((h, w), antialias=True),
        v2.SanitizeBoundingBoxes(min_size=2),
        v2.ToDtype(torch.float32, scale=True),
    ])


def eval_transforms(input_wh: tuple[int, int] = INPUT_WH) -> v2.Compose:
    w, h = input_wh
    return v2.Compose([v2.Resize((h, w), antialias=True), v2.ToDtype(torch.float32, scale=True)])


class DetectionDataset(torch.utils.data.Dataset):
    """Samples -> (image tensor in [0, 1], target) with torch labels ``class + 1``."""

    def __init__(self, samples: Sequence[Sample], transforms: Callable | None = None) -> None:
        self.samples = list(samples)
        self.transforms = transforms

    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, i: int):
        s = self.samples[i]
        rgb = load_image(s.image)  # upright (EXIF) and 8-bit, as the dataset reader measured it
        if rgb.shape[:2] != (s.height, s.width):
            raise DatasetError(f"{s.image}: is now {rgb.shape[1]}x{rgb.shape[0]}, was {s.width}x{s.height} when read")
        img = tv_tensors.Image(torch.from_numpy(rgb.copy()).permute(2, 0, 1).contiguous())
        boxes = tv_tensors.BoundingBoxes(torch.from_numpy(s.boxes.copy()), format="XYXY", canvas_size=img.shape[-2:])
        target = {"boxes": boxes, "labels": torch.from_numpy(s.labels.copy()) + 1}
        if self.transforms is not None:
            img, target = self.transforms(img, target)
        return img.as_subclass(torch.Tensor), {"boxes": target["boxes"].as_subclass(torch.Tensor).float(),
                                               "labels": target["labels"]}


def collate(batch):
    return tuple(zip(*batch))
