"""Pest detector: SSDLite-MobileNetV3 at 320x240, training, COCO evaluation, ONNX export and runtime.

``from vinescout.detection import Detector`` needs only numpy, Pillow, onnx and
onnxruntime (no torch); training, evaluation and export import torch when called.
"""

from vinescout.detection.classes import CLASSES, INPUT_WH
from vinescout.detection.errors import DatasetError, ImageError, ModelError, OptionError
from vinescout.detection.runtime import Detections, Detector

__all__ = ["CLASSES", "INPUT_WH", "DatasetError", "Detections", "Detector", "ImageError", "ModelError", "OptionError"]
