"""Pest detector: SSDLite-MobileNetV3 at 320x240, training, COCO evaluation, ONNX export and runtime."""
