"""Type stubs of the native module ``nest_rs._native`` (crates/nest-py/src)."""

from os import PathLike
from typing import Any, Iterator, Optional, Sequence, TypedDict, Union

import numpy as np
import numpy.typing as npt

_Path = Union[str, PathLike]
__version__: str

class NestError(Exception): ...
class DataError(NestError): ...
class ModelError(NestError): ...
class EvalError(NestError): ...

class Batch(TypedDict, total=False):
    """A collated batch: B samples, N agents (target first), T_h observed, T_f future steps."""

    agents: npt.NDArray[np.float32]  # [B, N, T_h, 8]: x, y, vx, vy, ax, ay, sin h, cos h
    agent_mask: npt.NDArray[np.float32]  # [B, N, T_h]
    agent_valid: npt.NDArray[np.float32]  # [B, N]
    agent_class: npt.NDArray[np.int64]  # [B, N]
    lanes: npt.NDArray[np.float32]  # [B, L, P, 4] (only with lanes)
    lane_valid: npt.NDArray[np.float32]  # [B, L] (only with lanes)
    future: npt.NDArray[np.float32]  # [B, T_f, 2], target frame
    future_mask: npt.NDArray[np.float32]  # [B, T_f]
    frames: npt.NDArray[np.float64]  # [B, 3]: origin_x, origin_y, heading
    future_world: npt.NDArray[np.float64]  # [B, T_f, 2], NaN where unannotated
    history_world: npt.NDArray[np.float64]  # [B, T_h, 2], NaN where unobserved
    sample_ids: list[str]
    agent_ids: list[list[str]]
    classes: list[str]
    dt: float
    metadata: dict[str, str]  # read_batch only

class Dataset:
    """Every sample of one dataset selection, built by nest-data as `cargo xtask` builds it."""

    def __init__(
        self,
        dataset: str,
        path: Optional[_Path] = None,
        fold: Optional[str] = None,
        split: str = "test",
        *,
        stride: int = 1,
        extra_targets: bool = False,
        every_scenario: bool = False,
        checkpoint: Optional[_Path] = None,
        model_window: bool = False,
        spec: Optional[dict[str, Any]] = None,
        target_only: bool = False,
    ) -> None: ...
    def __len__(self) -> int: ...
    def __getitem__(self, i: int) -> Batch: ...
    def collate(self, indices: Sequence[int]) -> Batch: ...
    def batches(
        self,
        batch_size: int,
        *,
        shuffle: bool = False,
        seed: int = 0,
        epoch: int = 0,
        drop_last: bool = False,
        rank: int = 0,
        world_size: int = 1,
    ) -> BatchIterator: ...
    @property
    def spec(self) -> dict[str, Any]: ...
    @property
    def sample_ids(self) -> list[str]: ...
    @property
    def report(self) -> dict[str, Any]:
        """`cargo xtask data inspect --json`'s summary: files, agents, samples, skipped by reason."""
    @property
    def name(self) -> str: ...
    @property
    def split(self) -> str: ...

class BatchIterator:
    """One rank's batches of one epoch."""

    def __len__(self) -> int: ...
    def __iter__(self) -> Iterator[Batch]: ...
    def __next__(self) -> Batch: ...
    @property
    def indices(self) -> list[list[int]]: ...

class Prediction(TypedDict, total=False):
    loc: npt.NDArray[np.float32]  # [B, K, T_f, 2], target frame
    scale: npt.NDArray[np.float32]  # [B, K, T_f, 2]
    logits: npt.NDArray[np.float32]  # [B, K]
    probs: npt.NDArray[np.float32]  # [B, K]
    world: npt.NDArray[np.float64]  # [B, K, T_f, 2], world frame
    hypergraphs: list[dict[str, Any]]  # with hypergraph=True

class Predictor:
    """A checkpoint's inference fast path (CPU), evaluated as `cargo xtask eval` does."""

    def __init__(self, path: _Path, *, eval_seed: int = 0) -> None: ...
    def predict(self, batch: Batch, *, hypergraph: bool = False) -> Prediction: ...
    @property
    def modes(self) -> int: ...
    @property
    def name(self) -> str: ...
    @property
    def config(self) -> dict[str, Any]: ...

def read_batch(path: _Path) -> Batch: ...
def write_batch(batch: Batch, path: _Path, extra: Optional[dict[str, str]] = None) -> None: ...
def metrics(
    modes: npt.NDArray[np.float64],
    probs: npt.NDArray[np.float64],
    gt: npt.NDArray[np.float64],
    *,
    ks: Sequence[int],
    dt: float,
    scales: Optional[npt.NDArray[np.float64]] = None,
    classes: Optional[Sequence[str]] = None,
    name: str = "model",
    argoverse: bool = False,
    argoverse_ks: Sequence[int] = (1, 6),
    miss_threshold: float = 2.0,
) -> dict[str, Any]: ...
def evaluate(
    predictor: Predictor,
    dataset: Dataset,
    *,
    batch_size: int = 64,
    argoverse: bool = False,
    argoverse_ks: Sequence[int] = (1, 6),
    miss_threshold: float = 2.0,
) -> dict[str, Any]: ...
def generate_highd(
    out: _Path,
    *,
    recordings: int = 1,
    seed: int = 0,
    duration: float = 300.0,
    lanes: int = 3,
    density: float = 15.0,
    truck_share: Optional[float] = None,
    position_noise: Optional[float] = None,
    noise_correlation: float = 0.0,
) -> list[dict[str, Any]]: ...
