"""The saved network run one sample at a time, its LSTM state carried from each sample to the next.

The offline :func:`driftlib.network.predict` runs a recording as one
sequence from a zero state, so both give the same angles, to float32
rounding. One step is a handful of small matrix-vector products in NumPy:
no autograd, no batching, no 128-sample windows.

>>> import numpy as np
>>> from driftlib.network import DriftNet, predict
>>> net = DriftNet.create(seed=0)
>>> voltage = np.sin(np.linspace(0, 6, 300)) * 0.3
>>> est = StreamingEstimator(net)
>>> stream = np.array([est.step(v) for v in voltage])
>>> bool(np.allclose(stream, predict(net, voltage), atol=1e-4))
True
"""
from __future__ import annotations

import time

import numpy as np

__all__ = ["StreamingEstimator", "inference_benchmark"]


def _sigmoid(x):
    return 1.0 / (1.0 + np.exp(-x))


class StreamingEstimator:
    """Angle (deg) per voltage sample from a :class:`~driftlib.network.DriftNet`, state carried on."""

    def __init__(self, net):
        self.load(net)
        self.reset()

    def load(self, net) -> None:
        """Use ``net``'s weights from the next sample on (one atomic swap; the state is kept)."""
        lstm, lin = net.static.lstm, net.static.linear
        dyn = net.dynamic

        def a(t):
            return t.detach().cpu().numpy().astype(np.float32).copy()

        self.hidden = lstm.hidden_size
        self._weights = (a(lstm.weight_ih_l0), a(lstm.weight_hh_l0), a(lstm.bias_ih_l0 + lstm.bias_hh_l0),
                         a(lin.weight), a(lin.bias), a(dyn.hidden.weight), a(dyn.hidden.bias),
                         a(dyn.out.weight)[0], float(dyn.out.bias.detach()[0]))
        self.input_channels = self._weights[0].shape[1]

    def reset(self) -> None:
        """Back to the zero state an offline prediction starts from."""
        self.h = np.zeros(self.hidden, np.float32)
        self.c = np.zeros(self.hidden, np.float32)

    def step(self, voltage_v) -> float:
        """One sample (a number, or C numbers) -> the angle (deg); the state moves on."""
        w_ih, w_hh, b, w_f, b_f, w_1, b_1, w_2, b_2 = self._weights
        n = self.hidden
        x = np.asarray(voltage_v, np.float32).reshape(-1)
        gates = w_ih @ x + w_hh @ self.h + b  # PyTorch's gate order: input, forget, cell, output
        sig = _sigmoid(gates)
        self.c = sig[n:2 * n] * self.c + sig[:n] * np.tanh(gates[2 * n:3 * n])
        self.h = sig[3 * n:] * np.tanh(self.c)
        features = np.maximum(w_f @ self.h + b_f, 0.0)
        return float(w_2 @ np.maximum(w_1 @ features + b_1, 0.0) + b_2)

def inference_benchmark(net, samples: int = 20000, seed: int = 0) -> dict:
    """Per-sample latency of :class:`StreamingEstimator` on this core (one thread): mean, p99, rate."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        voltage = np.random.default_rng(seed).normal(0.0, 0.1, samples)
        est = StreamingEstimator(net)
        for v in voltage[:200]:  # warm-up
            est.step(v)
        times = np.empty(samples)
        for i, v in enumerate(voltage):
            start = time.perf_counter()
            est.step(v)
            times[i] = time.perf_counter() - start
    finally:
        torch.set_num_threads(threads)
    return {"samples": samples, "mean_us": round(float(times.mean() * 1e6), 2),
            "p99_us": round(float(np.quantile(times, 0.99) * 1e6), 2),
            "rate_khz": round(float(1e-3 / times.mean()), 1)}
