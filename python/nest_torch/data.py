"""Training data for the twin: ``torch.utils.data`` over the native loader ``nest_rs``.

- :func:`batch_from_dict`: a ``nest_rs`` batch dict (numpy arrays) → :class:`~nest_torch.Batch`
  (``torch.from_numpy``, no copy);
- :class:`NestDataset`: a map-style ``torch.utils.data.Dataset`` over a ``nest_rs.Dataset``
  whose ``__getitems__(indices)`` is ``ds.collate(indices)`` (``nest_data::Batch::collate``);
- :class:`ShardedBatchSampler`: the index lists of one DDP rank, the sharded
  ``nest_data::Loader::order`` of ``nest_rs.Dataset.batches(..., rank=, world_size=)``;
- :func:`open_dataset`: ``nest_rs.Dataset(...)``, or :class:`BatchFileDataset` (a batch file of
  ``cargo xtask data batch`` behind the same interface) when ``nest_rs`` is not installed.

Sharding (``nest_rs``'s): global batch ``g`` is ``order[g B W : (g + 1) B W]``; rank ``r`` takes
its ``r``-th slice of ``B``; a last partial global batch of ``m`` samples is split into ``W``
contiguous near-equal parts (rank ``r`` gets ``m // W + (r < m % W)``); ``drop_last`` drops it.

Usage::

    ds = NestDataset(nest_rs.Dataset("eth_ucy", fold="zara1", split="train", checkpoint=ckpt))
    sampler = ShardedBatchSampler(ds, 32, seed=0, rank=rank, world_size=world)
    sampler.set_epoch(1)
    loader = torch.utils.data.DataLoader(ds, batch_sampler=sampler, collate_fn=ds.collate_fn)
"""

from __future__ import annotations

import os
from typing import Any, Iterator, Optional, Sequence

import numpy as np
import torch
from torch.utils.data import Dataset, Sampler

from .batch import Batch

__all__ = [
    "BatchFileDataset",
    "IndexedBatches",
    "NestDataset",
    "ShardedBatchSampler",
    "batch_from_dict",
    "have_nest_rs",
    "loader_order",
    "open_dataset",
    "shard",
]


def have_nest_rs() -> bool:
    """Whether the native module ``nest_rs`` imports."""
    try:
        import nest_rs  # noqa: F401
    except ImportError:
        return False
    return True


def batch_from_dict(d: dict[str, Any]) -> Batch:
    """A :class:`Batch` from a ``nest_rs`` batch dict (tensors share the numpy arrays)."""

    def t(name: str) -> Optional[torch.Tensor]:
        v = d.get(name)
        return None if v is None else torch.from_numpy(np.ascontiguousarray(v))

    frames = d.get("frames")
    return Batch(
        agents=t("agents"),
        agent_mask=t("agent_mask"),
        agent_valid=t("agent_valid"),
        agent_class=t("agent_class").to(torch.int64),
        future=t("future"),
        future_mask=t("future_mask"),
        lanes=t("lanes"),
        lane_valid=t("lane_valid"),
        sample_ids=[str(s) for s in d["sample_ids"]],
        dt=float(d["dt"]),
        agent_ids=d.get("agent_ids"),
        frames=None if frames is None else np.asarray(frames).tolist(),
    )


def shard(order: Sequence[int], batch_size: int, rank: int, world_size: int,
          drop_last: bool) -> list[list[int]]:
    """Rank ``rank``'s index lists of ``order`` (the sharding of the module docs)."""
    b, w = int(batch_size), int(world_size)
    if b < 1 or w < 1 or not 0 <= rank < w:
        raise ValueError(f"batch_size {b}, rank {rank}, world_size {w}")
    order = list(order)
    g = b * w
    out = []
    full = len(order) // g
    for i in range(full):
        out.append(order[i * g + rank * b: i * g + (rank + 1) * b])
    m = len(order) - full * g
    if m and not drop_last:
        rest = order[full * g:]
        q, r = divmod(m, w)
        start = rank * q + min(rank, r)
        part = rest[start: start + q + (1 if rank < r else 0)]
        if part:
            out.append(part)
    return out


class BatchFileDataset:
    """A batch file (``cargo xtask data batch --out FILE``) behind ``nest_rs.Dataset``'s
    interface (``len``, ``sample_ids``, ``collate``, ``batches``): the fallback when ``nest_rs``
    is not installed. Its shuffled order is ``torch.randperm`` keyed by seed and epoch, not
    ``nest_data::Loader::order``."""

    def __init__(self, path: str) -> None:
        from .io import load_batch

        self.path = os.fspath(path)
        self._batch = load_batch(self.path)
        self.sample_ids = list(self._batch.sample_ids)

    def __len__(self) -> int:
        return len(self.sample_ids)

    def collate(self, indices: Sequence[int]) -> dict[str, Any]:
        """The batch dict of ``indices`` (the file's padded widths)."""
        sel = self._batch.select([int(i) for i in indices])
        d: dict[str, Any] = {k: v.numpy() for k, v in sel.tensors().items()}
        d.update(sample_ids=sel.sample_ids, dt=sel.dt, agent_ids=sel.agent_ids,
                 frames=None if sel.frames is None else np.asarray(sel.frames, dtype=np.float64))
        return d

    def order(self, shuffle: bool, seed: int, epoch: int) -> list[int]:
        n = len(self)
        if not shuffle:
            return list(range(n))
        g = torch.Generator().manual_seed((int(seed) * 1_000_003 + int(epoch)) & (2**63 - 1))
        return torch.randperm(n, generator=g).tolist()

    def batches(self, batch_size: int, shuffle: bool = True, seed: int = 0, epoch: int = 1,
                drop_last: bool = False, rank: int = 0, world_size: int = 1):
        idx = shard(self.order(shuffle, seed, epoch), batch_size, rank, world_size, drop_last)
        return IndexedBatches(self, idx)


class IndexedBatches:
    """Batches of a source by index lists (``nest_rs.BatchIterator``'s interface: ``len``,
    iteration collating lazily, ``indices``)."""

    def __init__(self, source: Any, indices: list[list[int]]) -> None:
        self.source, self.indices = source, indices

    def __len__(self) -> int:
        return len(self.indices)

    def __iter__(self) -> Iterator[dict[str, Any]]:
        return (self.source.collate(i) for i in self.indices)


def loader_order(ds: Any, shuffle: bool, seed: int, epoch: int) -> list[int]:
    """The sample order of one epoch: ``nest_data::Loader::order`` for a ``nest_rs.Dataset``
    (read off the native loader's one-batch order, the sample ids mapped to indices)."""
    if hasattr(ds, "order") and callable(ds.order):
        return [int(i) for i in ds.order(shuffle, seed, epoch)]
    n = len(ds)
    it = ds.batches(batch_size=max(n, 1), shuffle=shuffle, seed=seed, epoch=epoch,
                    drop_last=False, rank=0, world_size=1)
    if hasattr(it, "indices"):  # nest_rs.BatchIterator: the indices, nothing collated
        return [int(i) for b in it.indices for i in b]
    index = {sid: i for i, sid in enumerate(ds.sample_ids)}
    if len(index) != n:
        raise ValueError("sample ids are not unique: the order cannot be read off the loader")
    out: list[int] = []
    for b in it:
        out.extend(index[s] for s in b["sample_ids"])
    return out


class NestDataset(Dataset):
    """``torch.utils.data.Dataset`` over a ``nest_rs.Dataset`` (or :class:`BatchFileDataset`).

    ``ds[i]`` is sample ``i``'s one-sample :class:`Batch`; ``ds.__getitems__(indices)`` the
    collated :class:`Batch` of ``indices`` in that order (what a ``DataLoader`` with a
    ``batch_sampler`` calls; pass ``collate_fn=NestDataset.collate_fn``)."""

    def __init__(self, source: Any) -> None:
        self.source = source

    def __len__(self) -> int:
        return len(self.source)

    @property
    def sample_ids(self) -> list[str]:
        return list(self.source.sample_ids)

    def __getitem__(self, index: int) -> Batch:
        return self.__getitems__([index])

    def __getitems__(self, indices: Sequence[int]) -> Batch:
        return batch_from_dict(self.source.collate([int(i) for i in indices]))

    @staticmethod
    def collate_fn(batch: Batch) -> Batch:
        """The identity: ``__getitems__`` already collates."""
        return batch


class ShardedBatchSampler(Sampler[list[int]]):
    """Rank ``rank``'s batches of ``batch_size`` indices: the sharded native order of the
    current epoch (:meth:`set_epoch`, 1-based as ``nest_data::Loader::order``)."""

    def __init__(self, dataset: Any, batch_size: int, shuffle: bool = True, seed: int = 0,
                 drop_last: bool = False, rank: int = 0, world_size: int = 1) -> None:
        self.source = dataset.source if isinstance(dataset, NestDataset) else dataset
        self.batch_size, self.shuffle, self.seed = int(batch_size), shuffle, int(seed)
        self.drop_last, self.rank, self.world_size = drop_last, int(rank), int(world_size)
        self.epoch = 1

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def _batches(self) -> list[list[int]]:
        it = self.source.batches(batch_size=self.batch_size, shuffle=self.shuffle,
                                 seed=self.seed, epoch=self.epoch, drop_last=self.drop_last,
                                 rank=self.rank, world_size=self.world_size)
        if hasattr(it, "indices"):  # nest_rs.BatchIterator: the native sharded order itself
            return [[int(i) for i in b] for b in it.indices]
        order = loader_order(self.source, self.shuffle, self.seed, self.epoch)
        return shard(order, self.batch_size, self.rank, self.world_size, self.drop_last)

    def __iter__(self) -> Iterator[list[int]]:
        return iter(self._batches())

    def __len__(self) -> int:
        n, g = len(self.source), self.batch_size * self.world_size
        full, m = divmod(n, g)
        if m == 0 or self.drop_last:
            return full
        q, r = divmod(m, self.world_size)
        return full + (1 if q + (1 if self.rank < r else 0) > 0 else 0)


def open_dataset(dataset: str, split: str, fold: Optional[str] = None,
                 path: Optional[str] = None, checkpoint: Optional[str] = None,
                 stride: Optional[int] = None, batch_file: Optional[str] = None) -> Any:
    """``nest_rs.Dataset(dataset, path=, fold=, split=, checkpoint=, stride=)``, or a
    :class:`BatchFileDataset` of ``batch_file`` (which wins when given)."""
    if batch_file is not None:
        return BatchFileDataset(batch_file)
    import nest_rs

    kwargs: dict[str, Any] = {"split": split}
    if fold is not None:
        kwargs["fold"] = fold
    if path is not None:
        kwargs["path"] = path
    if checkpoint is not None:
        kwargs["checkpoint"] = checkpoint
    if stride is not None:
        kwargs["stride"] = stride
    return nest_rs.Dataset(dataset, **kwargs)
