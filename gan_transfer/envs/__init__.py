"""Environments: the randomised FrozenLake, its maps and its exact model."""

from gan_transfer.envs.maps import (
    Map,
    all_valid_maps,
    as_map,
    generate_map,
    is_valid_map,
    map_id,
    split_maps,
    validate_map,
)
from gan_transfer.envs.randomised_frozen_lake import RandomisedFrozenLakeEnv

__all__ = [
    "Map",
    "RandomisedFrozenLakeEnv",
    "all_valid_maps",
    "as_map",
    "generate_map",
    "is_valid_map",
    "map_id",
    "split_maps",
    "validate_map",
]
