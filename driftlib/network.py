"""The network of the paper: a static LSTM part and a dynamic MLP part.

Static part: LSTM(C -> 16, one layer), Linear(16 -> 64), ReLU, with C the
number of input channels (1 for the paper's single piezo wire).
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

__all__ = ["StaticPart", "DynamicPart", "DriftNet", "predict", "as_input", "channels"]


class StaticPart(nn.Module):
    """LSTM(C, 16) -> Linear(16, 64) -> ReLU: the features the dynamic part maps to an angle."""

    def __init__(self, hidden: int = 16, features: int = 64, input_channels: int = 1):
        super().__init__()
        self.lstm = nn.LSTM(input_channels, hidden, num_layers=1, batch_first=True)
        self.linear = nn.Linear(hidden, features)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h, _ = self.lstm(x)  # (T, hidden) for an unbatched (T, C) input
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
    """Static part followed by dynamic part; maps voltage (V, C channels) to angle (deg)."""

    def __init__(self, input_channels: int = 1):
        super().__init__()
        self.input_channels = input_channels
        self.static = StaticPart(input_channels=input_channels)
        self.dynamic = DynamicPart()

    @classmethod
    def create(cls, seed: int, input_channels: int = 1) -> "DriftNet":
        """A network with PyTorch's default initialisation drawn from ``seed``."""
        generator_state = torch.random.get_rng_state()
        torch.manual_seed(seed)
        net = cls(input_channels)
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


def as_input(voltage_v) -> torch.Tensor:
    """A recording as the network's unbatched input: (T,) or (T, C) -> float32 (T, C)."""
    x = torch.as_tensor(np.asarray(voltage_v, dtype=np.float32))
    return x.reshape(-1, 1) if x.ndim == 1 else x


def channels(voltage_v) -> int:
    """Number of input channels of a recording: 1 for (T,), C for (T, C)."""
    shape = np.shape(voltage_v)
    return 1 if len(shape) == 1 else int(shape[1])


@torch.no_grad()
def predict(net: nn.Module, voltage_v: np.ndarray) -> np.ndarray:
    """Angle (deg) for a whole recording, evaluated as one sequence."""
    return net(as_input(voltage_v)).reshape(-1).numpy().astype(float)
