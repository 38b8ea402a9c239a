"""Training loops: the plain PyTorch loop and the fast engine that equals it.

Every strategy trains in *phases*: some epochs over the current task's
minibatches with a loss ::

    w_current * MSE(current) + w_replay * MSE(replay) + w_lwf * L1(current, previous model)

(the replay and LwF terms are optional), updating the static part, the
dynamic part or both. :func:`run_phase` runs a phase with either engine:

``"plain"``  what a straightforward loop does: every step runs the network
             on the batch, the replay batch and the frozen previous model.
``"fast"``   the same arithmetic without the waste. The previous model's
             outputs on the current batches never change within a task, so
             they are computed once; when the static part is frozen its
             features never change either, so they are computed once and
             the dynamic part is stepped by a hand-written forward/backward
             and Adam update over one flat parameter vector (no autograd
             graph, no optimizer bookkeeping per tensor). A phase that
             trains the static part (alone or with the dynamic part) runs
             each epoch as one compiled call (:mod:`driftlib.network_kernel`:
             the LSTM's recurrence forward and backward in numba, the
             large products in BLAS). When the dynamic part's hidden units
             are tied (equal weights, as from the authors' all-ones start:
             they then stay equal), a step computes one unit instead of
             256. The update is the same as
             ``torch.optim.Adam(weight_decay=...)``; a step's loss and
             gradient equal autograd's, and short runs agree with the plain
             loop to float32 rounding (tests/test_training.py). Over the
             paper's hundreds of epochs rounding differences grow as they
             do between two runs of the plain loop whose start differs in
             the 7th digit (training at lr 1e-3 is chaotic), so a long run
             of either engine is one draw from the same spread, not the
             same number.

Minibatches are 128 consecutive samples in order, each one sequence from a
zero state (the authors' "unbatched" LSTM input). Replay batches cycle
through the buffer, 128 samples at a time, one per current batch.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from .network import DriftNet, as_input

__all__ = ["LossWeights", "Batches", "ReplayBuffer", "run_phase", "FlatAdam", "QuadraticAnchor", "load_kernels"]


@dataclass(frozen=True)
class LossWeights:
    """Weights of the loss terms (the authors' defaults: 1, 2, 0.95)."""

    current: float = 1.0
    replay: float = 2.0
    lwf: float = 0.95


class Batches:
    """A recording cut into consecutive minibatches of ``batch_size`` samples.

    ``voltage_v`` is (T,) or (T, C); several recordings can be joined with
    :meth:`concat` (batches never straddle two recordings).
    """

    def __init__(self, voltage_v, angle_deg, batch_size: int = 128):
        x = as_input(voltage_v)
        y = torch.as_tensor(np.asarray(angle_deg, np.float32)).reshape(-1, 1)
        self.x = list(torch.split(x, batch_size))  # each (<=128, C): one sequence
        self.y = list(torch.split(y, batch_size))

    def __len__(self):
        return len(self.x)

    @classmethod
    def concat(cls, parts: list["Batches"]) -> "Batches":
        """The minibatches of several recordings, one after the other."""
        out = cls.__new__(cls)
        out.x = [x for p in parts for x in p.x]
        out.y = [y for p in parts for y in p.y]
        return out


class ReplayBuffer:
    """The first ``samples_per_task`` samples (one cycle) of every task learnt so far."""

    def __init__(self, samples_per_task: int = 200, batch_size: int = 128):
        self.samples_per_task, self.batch_size = samples_per_task, batch_size
        self.voltage: list[np.ndarray] = []
        self.angle: list[np.ndarray] = []

    def add(self, voltage_v, angle_deg) -> None:
        self.voltage.append(np.asarray(voltage_v, float)[: self.samples_per_task])
        self.angle.append(np.asarray(angle_deg, float)[: self.samples_per_task])

    def __len__(self):
        return len(self.voltage)

    def batches(self) -> Batches | None:
        """The buffer, concatenated and cut into minibatches (None when empty)."""
        if not self.voltage:
            return None
        return Batches(np.concatenate(self.voltage), np.concatenate(self.angle), self.batch_size)


def _mse(a, b):
    return torch.mean((a - b) ** 2)


def _l1(a, b):
    return torch.mean(torch.abs(a - b))


def _autograd_phase(net, current, replay, previous, epochs, optimizer, weights, on_epoch,
                    previous_out=None, penalty=None):
    """The plain loop; with ``previous_out`` the previous model's outputs are not recomputed."""
    replay_cycle = itertools.cycle(range(len(replay))) if replay is not None else None
    for epoch in range(epochs):
        total = 0.0
        for i, (x, y) in enumerate(zip(current.x, current.y)):
            out = net(x)
            loss = weights.current * _mse(out, y)
            if replay_cycle is not None:
                k = next(replay_cycle)
                loss = loss + weights.replay * _mse(net(replay.x[k]), replay.y[k])
            if previous_out is not None:
                loss = loss + weights.lwf * _l1(out, previous_out[i])
            elif previous is not None:
                with torch.no_grad():
                    target = previous(x)
                loss = loss + weights.lwf * _l1(out, target)
            if penalty is not None:
                loss = loss + penalty(net)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            total += loss.item()
        if on_epoch:
            on_epoch(epoch, total / len(current))


class FlatAdam:
    """``torch.optim.Adam`` (L2 weight decay, no amsgrad) over one flat vector.

    Parameters are views into ``self.param``, so one update is one compiled
    pass over the vector (:func:`driftlib.network_kernel.adam_update`)
    whatever the number of tensors. ``segments`` ((K, 3) start, end, copies;
    the whole vector by default) are the entries an update touches: with
    tied hidden units only unit 0's (:func:`driftlib.network_kernel.tied_segments`).
    """

    def __init__(self, tensors, lr=1e-3, betas=(0.9, 0.999), eps=1e-8, weight_decay=0.0,
                 state=None):
        from .network_kernel import all_segments

        self.shapes = [t.shape for t in tensors]
        self.param = torch.cat([t.detach().reshape(-1) for t in tensors]).clone()
        self.grad = torch.zeros_like(self.param)
        self.lr, self.betas, self.eps, self.weight_decay = lr, betas, eps, weight_decay
        self.m = torch.zeros_like(self.param)
        self.v = torch.zeros_like(self.param)
        self.step_count = 0
        if state is not None:  # continue a torch Adam's moments (the authors' variant)
            self.m, self.v, self.step_count = state
        self.segments = all_segments(self.param.numel())
        self._tie = None  # (offset, features, width) while only unit 0 is updated

    @classmethod
    def over(cls, param: torch.Tensor, grad: torch.Tensor, **kwargs) -> "FlatAdam":
        """An Adam that updates ``param`` in place from ``grad`` (both flat; views are fine)."""
        adam = cls([param], **kwargs)
        adam.param, adam.grad = param, grad
        return adam

    def tie(self, offset: int, features: int, width: int) -> bool:
        """Update only unit 0 of the dynamic part (starting at ``offset``) if its units are tied, exactly.

        Tied means equal weights for every hidden unit, in the parameters
        and in Adam's moments; then every unit's update is unit 0's
        (:func:`driftlib.network_kernel.tied_segments`). Returns whether it
        tied; :meth:`untie` copies unit 0 out afterwards.
        """
        from .network_kernel import is_tied, tied_segments

        tied = all(is_tied(t.numpy(), offset, features, width) for t in (self.param, self.m, self.v))
        if tied:
            self.segments = tied_segments(offset, features, width)
            self._tie = (offset, features, width)
        return tied

    def untie(self) -> None:
        """After a tied phase: every hidden unit's parameters and moments set to unit 0's."""
        from .network_kernel import all_segments, untie

        if self._tie is None:
            return
        for t in (self.param, self.m, self.v):
            untie(t.numpy(), *self._tie)
        self._tie = None
        self.segments = all_segments(self.param.numel())

    def views(self, flat):
        out, start = [], 0
        for shape in self.shapes:
            n = int(np.prod(shape))
            out.append(flat[start:start + n].view(shape))
            start += n
        return out

    @torch.no_grad()
    def step(self):
        from .network_kernel import adam_update

        self.step_count += 1
        adam_update(self.param.numpy(), self.grad.numpy(), self.m.numpy(), self.v.numpy(), self.step_count,
                    self.lr, self.betas[0], self.betas[1], self.eps, self.weight_decay, self.segments)


def _adam_state(optimizer, params):
    """(m, v, step) of a torch Adam for ``params``, flattened; None if it has not stepped."""
    states = [optimizer.state.get(p, {}) for p in params] if optimizer is not None else []
    if not states or not all("exp_avg" in s for s in states):
        return None
    steps = {int(s["step"]) for s in states}
    m = torch.cat([s["exp_avg"].reshape(-1) for s in states]).clone()
    v = torch.cat([s["exp_avg_sq"].reshape(-1) for s in states]).clone()
    return m, v, steps.pop()


def _schedule(epochs: int, n_current: int, n_replay: int):
    """The (current batch, replay batch) pairs of a phase and, per epoch and step, which pair it takes.

    Pairs as the plain loop makes them: replay batches cycle on across
    epochs, so step s (counted from 0 over the phase) takes replay batch
    ``s mod n_replay`` (0 when there is none). Returns ``(pairs, ids)``:
    the distinct pairs in order of first use and an (epochs, n_current)
    array of indices into them.
    """
    pairs, index = [], {}
    ids = np.empty((epochs, n_current), np.int64)
    for epoch in range(epochs):
        for i in range(n_current):
            key = (i, (epoch * n_current + i) % n_replay if n_replay else 0)
            if key not in index:
                index[key] = len(pairs)
                pairs.append(key)
            ids[epoch, i] = index[key]
    return pairs, ids


def _padded(rows: list[np.ndarray], width: int | None = None) -> np.ndarray:
    """Arrays of different lengths as the rows of one zero-padded float32 array."""
    width = width or max(len(r) for r in rows)
    out = np.zeros((len(rows), width) + rows[0].shape[1:], np.float32)
    for p, r in enumerate(rows):
        out[p, :len(r)] = r
    return out


def _adam_args(adam):
    return (adam.m.numpy(), adam.v.numpy(), adam.step_count + 1, adam.lr, adam.betas[0], adam.betas[1], adam.eps,
            adam.weight_decay, adam.segments)


@torch.no_grad()
def _fast_dynamic_phase(net, current, replay, previous_out, epochs, optimizer_args, weights,
                        on_epoch):
    """Dynamic part only, on precomputed static features; one compiled call per epoch.

    The current batch and its replay batch are stacked into one matrix, so a
    step is two large matrix products forward and two backward
    (:func:`driftlib.network_kernel.dynamic_step`; with tied hidden units,
    vector products). Everything that does not change within the phase
    (features, targets, per-row loss scales) is prepared once per (current
    batch, replay batch) pair; an epoch's steps then run in one call
    (:func:`driftlib.network_kernel.dynamic_epoch`).
    """
    from .network_kernel import dynamic_epoch

    dyn = net.dynamic
    n_cur = len(current)
    n_rep = len(replay) if replay is not None else 0
    feats = [net.static(x) for x in current.x]                      # each (n, 64)
    rep_feats = [net.static(x) for x in replay.x] if n_rep else []

    def stack(i, k):
        n = feats[i].shape[0]
        parts_f, parts_y = [feats[i]], [current.y[i].reshape(-1)]
        # d(loss)/d(out) per row before the error: 2 w / N for each MSE term.
        grad_scale = [torch.full((n,), 2.0 * weights.current / n)]
        if n_rep:
            r = rep_feats[k].shape[0]
            parts_f.append(rep_feats[k])
            parts_y.append(replay.y[k].reshape(-1))
            grad_scale.append(torch.full((r,), 2.0 * weights.replay / r))
        previous = previous_out[i].numpy() if previous_out is not None else np.zeros(n, np.float32)
        return torch.cat(parts_f).numpy(), torch.cat(parts_y).numpy(), torch.cat(grad_scale).numpy(), previous

    pairs, ids = _schedule(epochs, n_cur, n_rep)
    stacked = [stack(*key) for key in pairs]
    f_all, y_all, scale_all = (_padded([part[j] for part in stacked]) for j in range(3))
    previous_all = _padded([part[3] for part in stacked])
    n_rows = np.array([len(part[1]) for part in stacked], np.int64)
    n_current = np.array([len(part[3]) for part in stacked], np.int64)
    params = [dyn.hidden.weight, dyn.hidden.bias, dyn.out.weight, dyn.out.bias]
    adam = FlatAdam(params, **optimizer_args)
    flat, grad = adam.param.numpy(), adam.grad.numpy()
    lwf = float(weights.lwf) if previous_out is not None else 0.0
    features, width = dyn.hidden.in_features, dyn.hidden.out_features
    tied = adam.tie(0, features, width)
    for epoch in range(epochs):
        total = dynamic_epoch(ids[epoch], f_all, n_rows, y_all, scale_all, n_current, previous_all, lwf, flat, grad,
                              features, width, tied, *_adam_args(adam))
        adam.step_count += n_cur
        if on_epoch:
            on_epoch(epoch, total / n_cur)
    adam.untie()
    for p, v in zip(params, adam.views(adam.param)):
        p.copy_(v)


@dataclass(frozen=True)
class QuadraticAnchor:
    """A penalty ``weight / 2 * sum_i F_i (theta_i - a_i)^2`` over every parameter (EWC's anchor).

    ``importance`` and ``anchor`` hold one tensor per parameter of the
    network, in ``net.parameters()`` order. Calling it on a network gives
    the penalty as a differentiable scalar (the plain loop); the fast engine
    adds its gradient ``weight * F * (theta - a)`` directly.
    """

    weight: float
    importance: list
    anchor: list

    def __call__(self, net) -> torch.Tensor:
        return 0.5 * self.weight * sum((f * (p - a) ** 2).sum()
                                       for f, p, a in zip(self.importance, net.parameters(), self.anchor))


class _Sequences:
    """A current batch and its replay batch as padded sequences for the compiled step.

    ``x`` is (B, T, C) with zeros past each sequence's length (T: the
    longest, or ``steps``); ``rows`` picks the B*T flattened time steps that
    are real samples, current batch first, in the order of ``y`` and
    ``grad_scale``. With ``buffers`` it also holds the LSTM's buffers for a
    step (a step reads nothing in them past a sequence's length).
    """

    def __init__(self, xs, ys, scales, hidden, steps: int | None = None, buffers: bool = True):
        self.lengths = np.array([len(x) for x in xs], dtype=np.int64)
        n_seq, steps, n_in = len(xs), steps or int(self.lengths.max()), xs[0].shape[1]
        self.x = np.zeros((n_seq, steps, n_in), np.float32)
        for b, x in enumerate(xs):
            self.x[b, :len(x)] = x.numpy()
        self.rows = np.concatenate([np.arange(len(x)) + b * steps for b, x in enumerate(xs)]).astype(np.int64)
        self.y = np.concatenate([y.numpy().reshape(-1) for y in ys]).astype(np.float32)
        self.grad_scale = np.concatenate([np.full(len(x), s, np.float32) for x, s in zip(xs, scales)])
        self.n_current = len(xs[0])
        self.previous_out = np.zeros(self.n_current, np.float32)
        if not buffers:
            return
        self.h = np.zeros((n_seq, steps, hidden), np.float32)
        self.c, self.tanh_c, self.dh = (np.zeros_like(self.h) for _ in range(3))
        self.acts = np.zeros((n_seq, steps, 4 * hidden), np.float32)
        self.dgates = np.zeros_like(self.acts)

    def buffers(self):
        return self.h, self.c, self.acts, self.tanh_c


class _Pairs:
    """The :class:`_Sequences` of a phase's pairs (same B and T) stacked for :func:`network_epoch`."""

    def __init__(self, sequences: list[_Sequences]):
        self.x = np.stack([seq.x for seq in sequences])
        self.lengths = np.stack([seq.lengths for seq in sequences])
        self.rows = np.stack([np.pad(seq.rows, (0, self.x.shape[1] * self.x.shape[2] - len(seq.rows)))
                              for seq in sequences])
        self.n_rows = np.array([len(seq.rows) for seq in sequences], np.int64)
        self.y, self.grad_scale = _padded([seq.y for seq in sequences]), _padded([seq.grad_scale for seq in sequences])
        self.n_current = np.array([seq.n_current for seq in sequences], np.int64)
        self.previous_out = _padded([seq.previous_out for seq in sequences])


def _network_dims(net) -> np.ndarray:
    """(LSTM hidden units, input channels, static features, dynamic hidden units) of a DriftNet."""
    lstm = net.static.lstm
    return np.array([lstm.hidden_size, lstm.input_size, net.static.linear.out_features,
                     net.dynamic.hidden.out_features], dtype=np.int64)


def _flat_parameters(net) -> torch.Tensor:
    return torch.cat([p.detach().reshape(-1) for p in net.parameters()]).clone()


@torch.no_grad()
def _fast_network_phase(net, current, replay, previous, epochs, optimizer_args, weights, on_epoch,
                        train, anchor):
    """Static part or whole network, one compiled call per epoch (:func:`driftlib.network_kernel.network_epoch`).

    The step is the plain loop's: the current batch and its replay batch
    (each its own sequence from a zero state) through the LSTM, the linear
    layer and the dynamic part; the same weighted MSE, LwF and anchor terms;
    one Adam update of the trainable parameters (the static part's come
    first in the flat vector, so "static" trains a prefix of it). The
    previous model's outputs (LwF) come from the same compiled forward, so
    that on a task's first step they equal the network's exactly, as in the
    plain loop (an L1 term's gradient at zero is zero).
    """
    from .network_kernel import dynamic_offset, is_tied, network_epoch, network_forward, parameter_sizes

    sizes = parameter_sizes(net)
    n_static = int(sum(p.numel() for p in net.static.parameters()))
    n_train = n_static if train == "static" else int(sizes.sum())
    lstm = net.static.lstm
    dims = _network_dims(net)
    flat = _flat_parameters(net)
    grad = torch.zeros_like(flat)
    adam = FlatAdam.over(flat[:n_train], grad[:n_train], **optimizer_args)
    flat_np, grad_np = flat.numpy(), grad.numpy()
    # Tied hidden units (the authors' all-ones dynamic part): the step computes one unit
    # (network_kernel._dynamic_loss_gradient). Trained, they stay tied only if the anchor's
    # importances and anchors are tied too.
    features, width = int(dims[2]), int(dims[3])
    offset = dynamic_offset(sizes)
    tied = is_tied(flat_np, offset, features, width)
    previous_np = _flat_parameters(previous).numpy() if previous is not None else None
    lwf = float(weights.lwf) if previous is not None else 0.0
    if anchor is not None:
        importance = torch.cat([f.reshape(-1) for f in anchor.importance])[:n_train]
        anchored = torch.cat([a.reshape(-1) for a in anchor.anchor])[:n_train].numpy()
        anchor_scale = (anchor.weight * importance).numpy()
        if train != "static":
            tied = tied and is_tied(anchor_scale, offset, features, width) and is_tied(anchored, offset, features,
                                                                                      width)
    if tied and train != "static":
        tied = adam.tie(offset, features, width)
    n_cur = len(current)
    n_rep = len(replay) if replay is not None else 0
    pairs, ids = _schedule(epochs, n_cur, n_rep)
    steps = max(len(x) for x in current.x + (replay.x if n_rep else []))
    sequences = []
    for p, (i, k) in enumerate(pairs):
        xs, ys = [current.x[i]], [current.y[i]]
        scales = [2.0 * weights.current / len(current.x[i])]
        if n_rep:
            xs.append(replay.x[k]), ys.append(replay.y[k])
            scales.append(2.0 * weights.replay / len(replay.x[k]))
        sequences.append(_Sequences(xs, ys, scales, lstm.hidden_size, steps=steps, buffers=p == 0))
    packed = _Pairs(sequences)
    buffers = sequences[0]  # the LSTM's buffers serve every pair
    if previous_np is not None:  # the previous model's outputs on the current rows, once per pair
        for p, seq in enumerate(sequences):
            out = network_forward(seq.x, seq.lengths, seq.rows, previous_np, sizes, dims, *buffers.buffers())[3]
            packed.previous_out[p, :seq.n_current] = out[:seq.n_current]
    no_anchor = np.zeros(0, np.float32)
    for epoch in range(epochs):
        total = network_epoch(ids[epoch], packed.x, packed.lengths, packed.rows, packed.n_rows, packed.y,
                              packed.grad_scale, packed.n_current, packed.previous_out, lwf, flat_np, grad_np,
                              sizes, dims, train != "static", tied, *buffers.buffers(), buffers.dh,
                              buffers.dgates, n_train,
                              anchor_scale if anchor is not None else no_anchor,
                              anchored if anchor is not None else no_anchor, *_adam_args(adam))
        adam.step_count += n_cur
        if on_epoch:
            on_epoch(epoch, total / n_cur)
    adam.untie()
    torch.nn.utils.vector_to_parameters(flat, net.parameters())
    return adam


def _as_torch_adam(adam: FlatAdam, params, args) -> torch.optim.Adam:
    """A torch Adam over ``params`` holding ``adam``'s moments: a later phase continues it."""
    optimizer = torch.optim.Adam(params, **args)
    sizes = [p.numel() for p in params]
    for p, m, v in zip(params, torch.split(adam.m, sizes), torch.split(adam.v, sizes)):
        optimizer.state[p] = {"step": torch.tensor(float(adam.step_count)), "exp_avg": m.reshape(p.shape).clone(),
                              "exp_avg_sq": v.reshape(p.shape).clone()}
    return optimizer


def run_phase(net: DriftNet, current: Batches, *, epochs: int, train: str, optimizer=None,
              optimizer_args: dict | None = None, weights: LossWeights = LossWeights(),
              replay: Batches | None = None, previous: nn.Module | None = None,
              engine: str = "fast", on_epoch=None, penalty=None):
    """Run one training phase; return the optimizer to continue with (if any).

    train : ``"static"``, ``"dynamic"`` or ``"all"`` - the parts updated.
    optimizer : a torch optimizer over the trainable parameters; when None
        one is made from ``optimizer_args`` (Adam). A dynamic-only phase of
        the fast engine continues that optimizer's Adam moments.
    replay, previous : replay batches and the frozen previous model, or None
        to leave out the replay or the LwF term.
    penalty : ``penalty(net) -> scalar tensor`` added to every step's loss
        (e.g. EWC's :class:`QuadraticAnchor`); the fast engine knows the
        anchor's gradient, any other penalty runs the autograd loop.
    """
    if engine not in ("plain", "fast"):
        raise ValueError(f"engine must be 'plain' or 'fast', got {engine!r}")
    net.freeze("all")
    net.freeze(train, frozen=False)
    if previous is not None:
        previous.eval()
        for p in previous.parameters():
            p.requires_grad_(False)
    args = dict(optimizer_args or {"lr": 1e-3})
    trainable = [p for p in net.parameters() if p.requires_grad]
    if engine == "fast" and train == "dynamic" and penalty is None:
        dyn_params = list(net.dynamic.parameters())
        state = _adam_state(optimizer, dyn_params)
        if optimizer is not None:
            group = optimizer.param_groups[0]
            args = {"lr": group["lr"], "betas": group["betas"], "eps": group["eps"],
                    "weight_decay": group["weight_decay"]}
        previous_out = None
        if previous is not None:
            with torch.no_grad():
                previous_out = [previous(x).reshape(-1) for x in current.x]
        _fast_dynamic_phase(net, current, replay, previous_out, epochs, {**args, "state": state},
                            weights, on_epoch)
        return None
    if engine == "fast" and optimizer is None and (penalty is None or isinstance(penalty, QuadraticAnchor)):
        adam = _fast_network_phase(net, current, replay, previous, epochs, args, weights, on_epoch, train,
                                   penalty)
        return _as_torch_adam(adam, trainable, args)
    previous_out = None
    if engine == "fast" and previous is not None:
        with torch.no_grad():
            previous_out = [previous(x) for x in current.x]
    if optimizer is None:
        optimizer = torch.optim.Adam(trainable, **args)
    _autograd_phase(net, current, replay, previous, epochs, optimizer, weights, on_epoch, previous_out,
                    penalty)
    return optimizer


def load_kernels(input_channels: int = 1) -> float:
    """Compile (first run) or load from numba's cache every kernel of the fast engine; seconds taken.

    The first fast phase of a process pays this (1-3 s from the cache,
    20-50 s to compile after a fresh clone); a benchmark calls it first so
    that its timings are the training's.
    """
    import time

    start = time.perf_counter()
    net = DriftNet.create(0, input_channels)
    batches = Batches(np.zeros((8, input_channels)), np.zeros(8), batch_size=4)
    previous = DriftNet.create(1, input_channels)
    for train in ("dynamic", "all"):
        run_phase(net, batches, epochs=1, train=train, replay=batches, previous=previous)
    return time.perf_counter() - start
