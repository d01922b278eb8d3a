"""Per-sample training draws: :class:`KeyedDraws`, the training ``η`` and Gumbel noise of each
sample from its own generator, so that they do not depend on the batch, the shard or the DDP
rank a sample lands in, nor on the batch's padded width.

Each draw of sample ``b`` comes from a fresh ``torch.Generator`` seeded with the 63-bit
BLAKE2b hash of ``"{seed}/{step}/{sample_id}/{tag}"`` (``tag``: ``"eta"`` for the shortcut
draws ``η [N, s]``, ``"gumbel/{h}"`` for pooling iteration ``h``'s noise ``[s, K]``); the
values are those of :func:`~nest_torch.forming.unit_draws` (24-bit uniforms in ``(0, 1]``),
drawn row-major, so the first ``n`` rows of ``η`` are the same whatever the padded ``N``.

Rust's trainer draws from one ChaCha8 stream per epoch (per shard under ``step = sharded``):
its draws depend on the batch. These keyed draws are the twin's design (``nest_torch.train``).

Shapes: :meth:`KeyedDraws.unit` ``(tag, shape)`` → ``[B, *shape]`` f32.
"""

from __future__ import annotations

import hashlib
from typing import Sequence

import torch
from torch import Tensor

__all__ = ["KeyedDraws", "draw_seed"]


def draw_seed(seed: int, step: int, sample_id: str, tag: str) -> int:
    """The generator seed of one sample's draw (63 bits of BLAKE2b)."""
    text = f"{int(seed)}/{int(step)}/{sample_id}/{tag}".encode()
    return int.from_bytes(hashlib.blake2b(text, digest_size=8).digest(), "little") >> 1


class KeyedDraws:
    """The training draws of one batch: keyed by the run ``seed``, the optimiser ``step`` and
    each sample's id (see the module docs). Passed where the model takes a ``generator``."""

    def __init__(self, seed: int, step: int, sample_ids: Sequence[str]) -> None:
        self.seed = int(seed)
        self.step = int(step)
        self.sample_ids = list(sample_ids)

    def unit(self, tag: str, shape: Sequence[int]) -> Tensor:
        """``[B, *shape]`` uniforms in ``(0, 1]`` (24 bits), sample ``b``'s from its key."""
        rows = []
        for sid in self.sample_ids:
            g = torch.Generator().manual_seed(draw_seed(self.seed, self.step, sid, tag))
            rows.append(torch.randint(0, 1 << 24, tuple(shape), generator=g, dtype=torch.int64))
        if not rows:
            return torch.zeros((0, *shape), dtype=torch.float32)
        u = torch.stack(rows)
        return (u + 1).to(torch.float32) * (1.0 / 16777216.0)
