"""``RandomisedFrozenLake-v0``: gymnasium's FrozenLake over a distribution of random maps."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.envs.toy_text.frozen_lake import FrozenLakeEnv

from gan_transfer.envs.maps import Map, generate_map, map_id, validate_map
from gan_transfer.envs.model import REWARDS
from gan_transfer.hyperparameters import check_bool, check_choice, check_int, check_range, check_seed

RESAMPLE_MODES = ("never", "reset")
SCHEDULES = ("thesis", "fixed")
RENDER_MODES = (None, "human", "ansi", "rgb_array")
#: Largest map side (the priors' largest, :data:`gan_transfer.prior.limits.MAX_MAP_SIZE`): a 64x64 env builds in
#: 0.2 s and 50 MB; gymnasium's transition table grows as the square of the states (size=1000 took 1.9 GB, 27 s).
MAX_SIZE = 64


def _check_desc(desc: Any) -> Sequence[str] | str:
    """``desc`` as given, when it is a map id or a sequence of row strings of at most :data:`MAX_SIZE` rows."""
    if isinstance(desc, str):
        if len(desc) > MAX_SIZE * MAX_SIZE:
            raise ValueError(f"desc is a map id of {len(desc)} tiles; the largest map is {MAX_SIZE}x{MAX_SIZE}")
        return desc
    if not isinstance(desc, (list, tuple)) or not all(isinstance(r, str) for r in desc):
        raise ValueError(f"desc is {desc!r:.80}; expected a map: a list of row strings such as "
                         "['SFFF', 'FHFH', 'FFFH', 'HFFG'], or their id")
    if len(desc) > MAX_SIZE or any(len(r) > MAX_SIZE for r in desc):
        raise ValueError(f"desc has {len(desc)} rows; the largest map is {MAX_SIZE}x{MAX_SIZE}")
    return desc


class RandomisedFrozenLakeEnv(FrozenLakeEnv):
    """
    ## Description
    FrozenLake on a map drawn from the thesis's task distribution: each tile other than S (top
    left) and G (bottom right) is frozen with probability ``p``, otherwise a hole, redrawn until a
    4-connected path joins S and G. The map can be fixed (``desc`` or ``map_seed``) or redrawn at
    every reset (``resample="reset"``), which makes the env a distribution over tasks.

    ## Action Space
    ``Discrete(4)``: 0 LEFT, 1 DOWN, 2 RIGHT, 3 UP.

    ## Observation Space
    ``Discrete(size * size)``: the agent's cell, ``row * size + col``.

    ## Starting State
    The S tile (cell 0 for generated maps).

    ## Rewards
    ``reward="sparse"`` (default): 1 on reaching G, 0 otherwise. This is gymnasium's FrozenLake
    reward, the one the thesis author's data were made with and the one the agents' defaults are
    tuned for. ``reward="inverse_steps"`` (the thesis's stated design): ``2(size-1)/t`` on reaching
    G at step t of the episode (``6/t`` on 4x4), 0 otherwise.

    ## Episode End
    Termination on entering H or G. Truncation by a ``TimeLimit`` that ``gym.make`` applies: ``25 * size``
    steps (100 on 4x4 and 200 on 8x8, as gymnasium's FrozenLake-v1 and FrozenLake8x8-v1; 300 on 12x12;
    :class:`~gan_transfer.envs.step_limit.SizedTimeLimit`); ``gym.make(..., max_episode_steps=K)`` gives
    ``K`` instead, whatever the size. The class built directly has no limit, as gymnasium's envs.

    ## Arguments

    - ``desc``: an explicit map (rows, or the id); overrides ``size``, ``p`` and ``map_seed``.
    - ``size`` (4; 2 to :data:`MAX_SIZE` = 64, the priors' largest side), ``p`` (0.8, in (0, 1]), ``map_seed``
      (None: fresh entropy; else an integer in ``[0, 2**32 - 1]``), ``schedule`` ("thesis":
      ``p *= 1.05`` after each failed draw; "fixed").
    - ``is_slippery`` (True): the intended move and each perpendicular one with probability 1/3.
    - ``reward``: "sparse" (default) or "inverse_steps".
    - ``resample``: "never" or "reset" (a new map from the env's own ``np_random`` at every reset).
    - ``reset(options={"desc": rows})`` switches to another map of the same size.

    An argument of the wrong type or out of range is a ``ValueError`` naming it.

    ``info`` carries ``"map_id"`` (the rows joined) and ``"is_success"`` (whether G was reached).

    ## Version History

    - v0: initial version (before the first release the default reward became ``"sparse"``; the step limit,
      100 for every size at first, became ``25 * size``).
    """

    metadata = {"render_modes": ["human", "ansi", "rgb_array"], "render_fps": 4}

    def __init__(
        self,
        render_mode: str | None = None,
        desc: Sequence[str] | None = None,
        size: int = 4,
        p: float = 0.8,
        map_seed: int | None = None,
        is_slippery: bool = True,
        reward: str = "sparse",
        resample: str = "never",
        schedule: str = "thesis",
    ) -> None:
        if not any(render_mode is m or (isinstance(render_mode, str) and render_mode == m) for m in RENDER_MODES):
            raise ValueError(f"unknown render_mode {render_mode!r}; expected one of {RENDER_MODES}")
        if not isinstance(reward, str) or reward not in REWARDS:
            raise ValueError(f"unknown reward {reward!r}; expected one of {REWARDS}")
        if not isinstance(resample, str) or resample not in RESAMPLE_MODES:
            raise ValueError(f"unknown resample {resample!r}; expected one of {RESAMPLE_MODES}")
        check_choice(schedule, "schedule", SCHEDULES)
        is_slippery = check_bool(is_slippery, "is_slippery")
        p = check_range(p, "p (the probability of a frozen tile)", 0.0, 1.0, low_open=True)
        map_seed = check_seed(map_seed, "map_seed")
        if desc is None:
            check_int(size, "size", None, MAX_SIZE)  # the smallest size: generate_map's check
            rows = generate_map(size, p, np.random.default_rng(map_seed), schedule)
        else:
            rows = validate_map(_check_desc(desc))
        self.size = len(rows)
        self.p = float(p)
        self.schedule = schedule
        self.reward_type = reward
        self.resample = resample
        self.is_slippery = bool(is_slippery)
        self._render_mode_arg = render_mode
        self._elapsed = 0
        self._load_map(rows)

    def _load_map(self, rows: Map) -> None:
        """Install a map, rebuilding the transition table with gymnasium's own construction."""
        FrozenLakeEnv.__init__(self, render_mode=self._render_mode_arg, desc=list(rows), is_slippery=self.is_slippery)
        self.map: Map = rows
        self.map_id = map_id(rows)
        max_reward = 1.0 if self.reward_type == "sparse" else 2.0 * (self.size - 1)
        self.reward_range = (0.0, max_reward)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[int, dict]:
        gym.Env.reset(self, seed=seed)
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"options is {options!r:.80}; expected a dict or None")
        if options and options.get("desc") is not None:
            rows = validate_map(_check_desc(options["desc"]))
            if len(rows) != self.size:
                raise ValueError(f"reset desc is {len(rows)}x{len(rows)}, but this env is {self.size}x{self.size}")
            self._load_map(rows)
        elif self.resample == "reset":
            self._load_map(generate_map(self.size, self.p, self.np_random, self.schedule))
        obs, info = FrozenLakeEnv.reset(self)
        self._elapsed = 0
        info["map_id"] = self.map_id
        return obs, info

    def step(self, action: int) -> tuple[int, float, bool, bool, dict]:
        obs, _, terminated, truncated, info = FrozenLakeEnv.step(self, action)
        self._elapsed += 1
        success = bool(terminated and self.desc.flat[obs] == b"G")
        if not success:
            reward = 0.0
        elif self.reward_type == "sparse":
            reward = 1.0
        else:
            reward = 2.0 * (self.size - 1) / self._elapsed
        info["map_id"] = self.map_id
        info["is_success"] = success
        return obs, reward, terminated, truncated, info
