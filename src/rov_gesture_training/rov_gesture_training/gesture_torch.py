# SPDX-License-Identifier: Apache-2.0
"""The gesture network in torch, for training and as the reference of the numpy pass.

Only the training (training.py, train_gesture --convert) and the tests import this module;
the run-time classifier (rov_teleop_perception.gesture_model) reads the exported numpy
weights and never imports it.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from rov_teleop_perception.features import FEATURE_SIZES, featurise, LANDMARKS
from rov_teleop_perception.gesture_model import (
    GestureClassifier,
    metadata_path,
    ModelError,
    PAPER_LAYERS,
)
from rov_teleop_perception.preprocess import validate_features
import torch
from torch import nn


class GestureMLP(nn.Module):
    """The paper's network by default; forward returns logits (softmax at inference).

    ``hidden`` (20, 10) and the dropouts are the paper's; Dropout(dropout_in) sits on the
    input and Dropout(dropout_hidden) after the first hidden layer, as in the paper.
    ``inputs`` is 42 for the paper's inputs (features.py names the others).
    """

    def __init__(self, hidden: tuple[int, ...] = PAPER_LAYERS[1:-1],
                 dropout_in: float = 0.2, dropout_hidden: float = 0.4,
                 inputs: int = PAPER_LAYERS[0]) -> None:
        super().__init__()
        layers: list[nn.Module] = [nn.Dropout(dropout_in)]
        fan_in = inputs
        for i, width in enumerate(hidden):
            layers += [nn.Linear(fan_in, width), nn.ReLU()]
            if i == 0:
                layers.append(nn.Dropout(dropout_hidden))
            fan_in = width
        layers.append(nn.Linear(fan_in, PAPER_LAYERS[-1]))
        self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)

    def set_dropout(self, enabled: bool) -> None:
        """Switch the dropout layers off (the settling phase) or back to their rates."""
        for module in self.net:
            if isinstance(module, nn.Dropout):
                # trained_p: the rate it was built with (an attribute of ours on the layer)
                if not hasattr(module, 'trained_p'):
                    module.trained_p = module.p
                module.p = float(module.trained_p) if enabled else 0.0


def count_parameters(model: nn.Module) -> int:
    """Count the trainable parameters (1,092 for the paper's GestureMLP)."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)


def linear_layers(model: GestureMLP) -> list[nn.Linear]:
    return [m for m in model.net if isinstance(m, nn.Linear)]


def to_classifier(model: GestureMLP, metadata: dict | None = None,
                  features: str = LANDMARKS) -> GestureClassifier:
    """Export a trained module's weights to the numpy classifier."""
    layers = [(m.weight.detach().numpy().copy(), m.bias.detach().numpy().copy())
              for m in linear_layers(model)]
    return GestureClassifier(layers, metadata, features=features)


def to_module(clf: GestureClassifier) -> GestureMLP:
    """Rebuild the torch module (eval mode) from a classifier's weights."""
    model = GestureMLP(hidden=clf.layer_sizes[1:-1], inputs=FEATURE_SIZES[clf.features])
    with torch.no_grad():
        for module, (w, b) in zip(linear_layers(model), clf.layers, strict=True):
            module.weight.copy_(torch.as_tensor(w, dtype=torch.float32))
            module.bias.copy_(torch.as_tensor(b, dtype=torch.float32))
    return model.eval()


def torch_proba(clf: GestureClassifier, batch: np.ndarray) -> np.ndarray:
    """Run the torch reference: (N, 42) preprocessed -> (N, 2), no_grad, eval mode."""
    arr = featurise(clf.features, validate_features(batch))
    model = to_module(clf)
    with torch.no_grad():
        logits = model(torch.as_tensor(arr, dtype=torch.float32))
        return torch.softmax(logits, dim=1).numpy().astype(np.float64)


def convert_state_dict(pt_path: str | Path, npz_path: str | Path) -> Path:
    """Convert an older torch state_dict model (.pt) and its JSON to the .npz format."""
    try:
        state = torch.load(pt_path, map_location='cpu', weights_only=True)
        weights = [k for k in state if k.endswith('.weight')]
        layers = [(state[k].numpy(), state[k[:-len('weight')] + 'bias'].numpy())
                  for k in sorted(weights, key=lambda k: int(k.split('.')[1]))]
    except Exception as exc:  # noqa: BLE001 - torch raises many kinds for a bad file
        raise ModelError(f'{pt_path}: not a torch state_dict of the gesture MLP: '
                         f'{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}'
                         ) from None
    meta_file = metadata_path(pt_path)
    metadata = json.loads(meta_file.read_text()) if meta_file.is_file() else {}
    return GestureClassifier(layers, metadata).save(npz_path)
