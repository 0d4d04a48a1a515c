"""Policy networks and cooperative coevolution on the kinematic twin.

``train(TrainConfig(), seed)`` runs the paper's offline training; ``save_training`` writes
it into a folder and ``load_populations`` reads back what the mission needs.
"""

from .coevolution import (
    DEFAULT_PRESET,
    FITNESSES,
    PRESETS,
    SELECTIONS,
    EpochRecord,
    TrainConfig,
    TrainResult,
    homing_fitness,
    lone_worlds,
    train,
)
from .evaluate import rollout
from .policy import TeamWeights, init_genomes, n_params, unpack
from .populations import Populations
from .storage import (
    FILES,
    MAX_TRAJECTORY_CELLS,
    load_final_performance,
    load_policies,
    load_populations,
    load_training_record,
    populations_of,
    save_training,
    train_into,
)

__all__ = [
    "DEFAULT_PRESET",
    "FILES",
    "FITNESSES",
    "MAX_TRAJECTORY_CELLS",
    "PRESETS",
    "SELECTIONS",
    "EpochRecord",
    "PolicyNet",
    "Populations",
    "TeamWeights",
    "TrainConfig",
    "TrainResult",
    "homing_fitness",
    "init_genomes",
    "lone_worlds",
    "load_final_performance",
    "load_policies",
    "load_populations",
    "load_training_record",
    "n_params",
    "policy_net",
    "populations_of",
    "rollout",
    "save_training",
    "torch_threads",
    "train",
    "train_into",
    "unpack",
]

# The torch module is imported on first use only: training runs no torch.
_TORCH_NAMES = ("PolicyNet", "policy_net", "torch_threads")


def __getattr__(name: str):
    if name in _TORCH_NAMES:
        from . import torch_policy

        return getattr(torch_policy, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
