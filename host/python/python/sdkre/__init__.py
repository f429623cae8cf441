"""sdkre for Python: reward functions compiled from Rust source (or any `reward` component) and
run in sdkre's WebAssembly sandbox, called on whole numpy batches.

    import numpy as np, sdkre
    reward = sdkre.compile(source, "cart-pole")          # or sdkre.load("r.wasm")
    total, units = reward.compute(np.zeros((64, reward.row_width), np.float32))

Every failure raises a subclass of `sdkre.RewardError` named after its category
(`ValidateError`, `CompileError`, `FuelError`, `TimeoutError`, ...); a reward that failed can be
called again (a trapped sandbox instance is replaced).
"""

import json as _json

from ._sdkre import (
    CompileError,
    FuelError,
    InputError,
    LoadError,
    MemoryLimitError,
    NonFiniteError,
    PanicError,
    Reward,
    RewardError,
    SetupError,
    ShapeError,
    StackError,
    TaskError,
    TimeoutError,
    ValidateError,
    __version__,
    compile,
    load,
    random_rows,
    task_names,
)
from ._sdkre import task_layout_json as _task_layout_json

__all__ = [
    "CompileError",
    "FuelError",
    "InputError",
    "LoadError",
    "MemoryLimitError",
    "NonFiniteError",
    "PanicError",
    "Reward",
    "RewardError",
    "SetupError",
    "ShapeError",
    "StackError",
    "TaskError",
    "TimeoutError",
    "ValidateError",
    "__version__",
    "compile",
    "load",
    "random_rows",
    "task_layout",
    "task_names",
]


def task_layout(task):
    """The row layout of a task (a built-in name or a task file): a dict with `task`, `hash`
    (the layout hash a component reports), `row_width` and `fields` (each with `name`, `offset`,
    `width`, `kind`, `unit` and `doc`; the last field is `actions`)."""
    return _json.loads(_task_layout_json(task))


from .training_log import TrainingLog, TrainingLogError  # noqa: E402

__all__ += ["TrainingLog", "TrainingLogError"]
