"""What the jobs of one grid share on a Dask cluster: its trials' base and naive models, its corrections.

On one machine the jobs of a grid share a dict, or a ``multiprocessing.Manager``
dict across the local pool (:func:`driftlib.benchmark.execute_trials`). On a
cluster the jobs run in other processes, often on other machines, so
:class:`ClusterStore` keeps the same entries (strings to bytes: pickled models,
never a class the scheduler would have to import) in the scheduler's metadata,
under one key per grid. It is a mapping as far as
:class:`~driftlib.strategies.SharedModels` needs one (``get`` and item
assignment), plus :meth:`ClusterStore.lock`: the jobs of a trial start
together on a cluster, so the first to need a model trains it while the
others wait for it under a ``distributed.Lock``, instead of each training its
own (that would cost time, never a number).

Example
-------
>>> store = ClusterStore("grid-1")
>>> store.entry(("model", 0, "naive"))
['driftlib', 'grid-1', "('model', 0, 'naive')"]
"""
from __future__ import annotations

import uuid

__all__ = ["ClusterStore"]

PREFIX = "driftlib"


class ClusterStore:
    """A grid's store in the scheduler's metadata (``Client.set_metadata``), picklable into every job.

    ``grid_id`` keeps one grid's entries apart from another's on a shared
    scheduler; :meth:`clear` drops them when the grid ends. The jobs reach
    the scheduler through the client of the worker they run on.
    """

    def __init__(self, grid_id: str | None = None):
        self.grid_id = grid_id or f"grid-{uuid.uuid4().hex}"

    def entry(self, key) -> list:
        """The metadata keys of ``key`` (any tuple of strings and numbers)."""
        return [PREFIX, self.grid_id, repr(key)]

    @staticmethod
    def _client(client=None):
        from distributed import get_client

        return client or get_client()

    def get(self, key, default=None):
        return self._client().get_metadata(self.entry(key), default=default)

    def __setitem__(self, key, value: bytes) -> None:
        self._client().set_metadata(self.entry(key), value)

    def lock(self, key):
        """A cluster-wide lock for ``key``: whoever holds it trains what ``key`` names, once.

        A ``distributed.Lock`` is a lease the holder keeps renewing; should
        it lapse (a stalled worker), a second job trains the model too,
        which costs time, never a number. The scheduler keeps each lock's
        name after the grid (a few dozen small entries per grid).
        """
        from distributed import Lock

        return Lock(f"{PREFIX}-{self.grid_id}-{key!r}")

    def clear(self, client=None) -> None:
        """Drop every entry of this grid from the scheduler (its models are no longer needed)."""
        self._client(client).set_metadata([PREFIX, self.grid_id], None)
