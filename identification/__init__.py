"""identification: fitting jaxaero models to measured data by gradient descent."""

from .loops import (
    LoopFitResult,
    LoopRecord,
    LoopSet,
    closed_form,
    fit_loops,
    predict,
    prepare_loops,
    read_loops_csv,
    vstar_weights,
    write_loops_csv,
)

__all__ = [
    "LoopFitResult",
    "LoopRecord",
    "LoopSet",
    "closed_form",
    "fit_loops",
    "predict",
    "prepare_loops",
    "read_loops_csv",
    "vstar_weights",
    "write_loops_csv",
]
