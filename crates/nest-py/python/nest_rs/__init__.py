"""nest_rs: nest's Rust data pipeline, inference fast path and metrics, from Python.

Every dataset adapter of ``nest-data`` (ETH/UCY, highD and its generator, NGSIM ``.mat`` and
CSV, nuScenes, Argoverse 1 and 2, CommonRoad), with the options of ``cargo xtask``; seeded,
sharded batches as numpy arrays (the fields and shapes of ``nest_data::Batch`` and of the
batch file); a checkpoint's inference fast path; ``nest-eval``'s metrics. Errors are
``NestError`` subclasses carrying the Rust message.

>>> import nest_rs
>>> ds = nest_rs.Dataset("eth_ucy", fold="zara1", split="test",
...                      checkpoint="weights/eth_ucy-zara1.safetensors")
>>> p = nest_rs.Predictor("weights/eth_ucy-zara1.safetensors")
>>> print(nest_rs.evaluate(p, ds)["markdown"])          # doctest: +SKIP
"""

from ._native import (
    BatchIterator,
    DataError,
    Dataset,
    EvalError,
    ModelError,
    NestError,
    Predictor,
    __version__,
    evaluate,
    generate_highd,
    metrics,
    read_batch,
    write_batch,
)

#: The batch-file tensors of a batch dict, in ``nest_data::batch_file`` order (``lanes`` and
#: ``lane_valid`` only when present).
BATCH_TENSORS = (
    "agents",
    "agent_mask",
    "agent_valid",
    "agent_class",
    "lanes",
    "lane_valid",
    "future",
    "future_mask",
)

__all__ = [
    "BATCH_TENSORS",
    "BatchIterator",
    "DataError",
    "Dataset",
    "EvalError",
    "ModelError",
    "NestError",
    "Predictor",
    "__version__",
    "evaluate",
    "generate_highd",
    "metrics",
    "read_batch",
    "write_batch",
]
