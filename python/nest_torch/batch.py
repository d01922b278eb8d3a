"""A collated batch of samples, the twin of ``nest_data::Batch``.

Shapes (``B`` samples, ``N`` agents, ``L`` lanes, ``P`` points per lane):

=============== ==================== ====== =============================================
field           shape                dtype  meaning
=============== ==================== ====== =============================================
``agents``      ``[B, N, t_h, 8]``   f32    ``[x, y, vx, vy, ax, ay, sin h, cos h]``
``agent_mask``  ``[B, N, t_h]``      f32    1 where annotated
``agent_valid`` ``[B, N]``           f32    1 for a real agent (agent 0 the target)
``agent_class`` ``[B, N]``           i64    class index ``0..4``
``lanes``       ``[B, L, P, 4]``     f32    ``[x, y, dx, dy]``, ``None`` without lanes
``lane_valid``  ``[B, L]``           f32    1 for a real lane, ``None`` without lanes
``future``      ``[B, t_f, 2]``      f32    target future (target frame)
``future_mask`` ``[B, t_f]``         f32    1 where the future is annotated
=============== ==================== ====== =============================================
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Optional

import torch
from torch import Tensor

__all__ = ["Batch", "FEAT_VX", "FEAT_VY", "TENSOR_NAMES"]

#: Feature index of the x velocity (``nest_data::sample::FEAT_VX``).
FEAT_VX: int = 2
#: Feature index of the y velocity.
FEAT_VY: int = 3
#: The tensor names of a batch file (``nest_data::batch_file::BATCH_TENSORS``).
TENSOR_NAMES: tuple[str, ...] = (
    "agents",
    "agent_mask",
    "agent_valid",
    "agent_class",
    "lanes",
    "lane_valid",
    "future",
    "future_mask",
)


@dataclass
class Batch:
    """A padded batch (see the module docs for shapes)."""

    agents: Tensor
    agent_mask: Tensor
    agent_valid: Tensor
    agent_class: Tensor
    future: Tensor
    future_mask: Tensor
    sample_ids: list[str]
    dt: float
    lanes: Optional[Tensor] = None
    lane_valid: Optional[Tensor] = None
    agent_ids: Optional[list[list[str]]] = None
    frames: Optional[list[list[float]]] = None
    metadata: dict[str, str] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.sample_ids)

    def tensors(self) -> dict[str, Tensor]:
        """The batch tensors under their file names (``lanes``/``lane_valid`` when present)."""
        out = {name: getattr(self, name) for name in TENSOR_NAMES}
        return {k: v for k, v in out.items() if v is not None}

    def to(self, device: torch.device | str) -> "Batch":
        """The same batch with every tensor on ``device``."""
        moved = {k: v.to(device) for k, v in self.tensors().items()}
        return replace(self, **moved)

    def select(self, index: list[int]) -> "Batch":
        """The samples ``index`` (in that order), same padded widths."""
        idx = torch.tensor(index, dtype=torch.long)
        moved = {k: v.index_select(0, idx.to(v.device)) for k, v in self.tensors().items()}
        return replace(
            self,
            sample_ids=[self.sample_ids[i] for i in index],
            agent_ids=None if self.agent_ids is None else [self.agent_ids[i] for i in index],
            frames=None if self.frames is None else [self.frames[i] for i in index],
            **moved,
        )
