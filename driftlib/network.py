"""The network of the paper: a static LSTM part and a dynamic MLP part.

Static part: LSTM(1 -> 16, one layer), Linear(16 -> 64), ReLU.
Dynamic part: Linear(64 -> 256), ReLU, Linear(256 -> 1).

The authors feed a "raw, unbatched 1-D signal": a tensor of shape (T, 1),
which PyTorch's LSTM treats as ONE sequence of T steps starting from a zero
state. Training minibatches are 128 consecutive samples, so each is its own
sequence; a test recording is evaluated as a single sequence.

Example
-------
>>> import torch
>>> net = DriftNet.create(seed=0)
>>> net(torch.zeros(128, 1)).shape
torch.Size([128, 1])
"""
from __future__ import annotations

import numpy as np
import torch
from torch import nn

__all__ = ["StaticPart", "DynamicPart", "DriftNet", "predict"]


class StaticPart(nn.Module):
    """LSTM(1, 16) -> Linear(16, 64) -> ReLU: the features the dynamic part maps to an angle."""

    def __init__(self, hidden: int = 16, features: int = 64):
        super().__init__()
        self.lstm = nn.LSTM(1, hidden, num_layers=1, batch_first=True)
        self.linear = nn.Linear(hidden, features)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h, _ = self.lstm(x)  # (T, hidden) for an unbatched (T, 1) input
        return torch.relu(self.linear(h))


class DynamicPart(nn.Module):
    """Linear(64, 256) -> ReLU -> Linear(256, 1): the part adapted to each drift."""

    def __init__(self, features: int = 64, hidden: int = 256):
        super().__init__()
        self.hidden = nn.Linear(features, hidden)
        self.out = nn.Linear(hidden, 1)

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        return self.out(torch.relu(self.hidden(f)))

    def set_to_ones(self) -> None:
        """Weights 1 and biases 0, as the authors start (and freeze) it for base training."""
        with torch.no_grad():
            for layer in (self.hidden, self.out):
                layer.weight.fill_(1.0)
                layer.bias.zero_()


class DriftNet(nn.Module):
    """Static part followed by dynamic part; maps voltage (V) to angle (deg)."""

    def __init__(self):
        super().__init__()
        self.static = StaticPart()
        self.dynamic = DynamicPart()

    @classmethod
    def create(cls, seed: int) -> "DriftNet":
        """A network with PyTorch's default initialisation drawn from ``seed``."""
        generator_state = torch.random.get_rng_state()
        torch.manual_seed(seed)
        net = cls()
        torch.random.set_rng_state(generator_state)
        return net

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.dynamic(self.static(x))

    def freeze(self, part: str, frozen: bool = True) -> None:
        """Freeze (or unfreeze) ``"static"``, ``"dynamic"`` or ``"all"``."""
        modules = [self.static, self.dynamic] if part == "all" else [getattr(self, part)]
        for module in modules:
            for p in module.parameters():
                p.requires_grad_(not frozen)


@torch.no_grad()
def predict(net: nn.Module, voltage_v: np.ndarray) -> np.ndarray:
    """Angle (deg) for a whole recording, evaluated as one sequence."""
    x = torch.as_tensor(np.asarray(voltage_v, dtype=np.float32)).reshape(-1, 1)
    return net(x).reshape(-1).numpy().astype(float)
