"""nest_torch: the PyTorch twin of the Rust/candle NEST trajectory predictor.

The Rust sources (``crates/nest-model``, ``crates/nest-hypergraph``) are the specification:
the same ``state_dict`` keys as the Rust ``vb.pp(..)`` names, the same masking semantics,
the same keyed ``η`` draws bit for bit, the same checkpoint and batch file formats.

Example::

    import nest_torch
    model = nest_torch.load("weights/eth_ucy-zara1.safetensors")
    batch = nest_torch.load_batch("tests/golden/batches/eth_ucy-zara1-test.safetensors")
    out = model.predict(batch)          # loc, scale [B, K, t_f, 2], probs [B, K], ...
"""

from .batch import Batch
from .config import ConfigError, NestConfig
from .eta import EtaKey
from .io import CheckpointError, load, load_batch, save, save_batch
from .loss import LossNorm, LossParts, NestLoss, membership_prior, model_loss
from .model import NestModel, NestOutput

__all__ = [
    "Batch",
    "CheckpointError",
    "ConfigError",
    "EtaKey",
    "LossNorm",
    "LossParts",
    "NestConfig",
    "NestLoss",
    "NestModel",
    "NestOutput",
    "load",
    "load_batch",
    "membership_prior",
    "model_loss",
    "save",
    "save_batch",
]

__version__ = "0.1.0"
