"""Deep back-ends (issue 9): torchvision detectors, DeepLabv3+ segmenters, ONNX deployment and an
optional Ultralytics YOLO adapter.

Nothing here imports torch, torchvision, onnxruntime or ultralytics at package import: each module
imports its heavy stack when first used and raises :class:`~pomona.errors.MissingDependencyError`
naming the extra to install (``pip install 'pomona[deep]'``, ``'pomona[onnx]'``). No weights are
ever downloaded: models train from scratch or start from a weights file the user passes.
"""

from __future__ import annotations
