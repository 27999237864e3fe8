"""The tabular view of a MiniGrid env: one pinned layout, a ``Discrete`` state, the three movement actions."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from gan_transfer.families.minigrid import MINIGRID_IDS, N_DIRECTIONS, read_layout, state_of


def _check_seed(seed: Any, what: str) -> None:
    """A layout seed is a non-negative integer (MiniGrid seeds its generator with it)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"{what} is {seed!r}; expected a non-negative integer")


class MiniGridTask(gym.Wrapper):
    """
    ## Description
    A MiniGrid env (``env.unwrapped`` is MiniGrid's own, as with MiniGrid's wrappers) seen as a tabular task:
    the layout is pinned (MiniGrid draws a new one at every unseeded reset; this wrapper reseeds MiniGrid with
    ``layout_seed`` at each reset), so an agent learns one task, e.g. with Stable-Baselines3.

    ## Action Space
    ``Discrete(3)``: 0 turn left, 1 turn right, 2 forward (MiniGrid's first three actions).

    ## Observation Space
    ``Discrete(size * size * 4)``: ``(y * size + x) * 4 + direction`` of the agent (directions 0 east, 1 south,
    2 west, 3 north).

    ## Starting State
    Cell ``(1, 1)`` facing east, as MiniGrid's generator places the agent.

    ## Rewards
    MiniGrid's: ``1 - 0.9 * step_count / max_steps`` on reaching the goal, 0 otherwise.

    ## Episode End
    Termination on entering lava or the goal; truncation at MiniGrid's ``max_steps`` (``4 * size**2``), by
    MiniGrid's env itself (the registration adds no ``TimeLimit``).

    ## Arguments

    - ``env``: a MiniGrid env (from ``gym.make("MiniGrid-...")``).
    - ``layout_seed``: the seed whose layout is pinned, the layout MiniGrid's own ``reset(seed=layout_seed)``
      draws. ``None`` (default): gymnasium's convention, as MiniGrid's own envs: the layout is the one of the
      **first** ``reset(seed=...)`` (fresh entropy when that reset has no seed) and is then pinned, so
      ``PPO(env, seed=0)`` or ``QLearning(env, seed=0)`` made twice train on the same layout.

    After the layout is pinned, ``reset(seed=...)`` does not change it (it seeds the action space only); the
    dynamics are deterministic. ``layout_seed`` and ``layout_id`` are ``None`` until then. ``info`` carries
    ``"layout_id"`` (the rows of :func:`~gan_transfer.families.minigrid.read_layout` joined), ``"layout_seed"``
    and, after a step, ``"is_success"``.

    ## Version History
    - v0: initial version.
    """

    def __init__(self, env: gym.Env, layout_seed: int | None = None) -> None:
        super().__init__(env)
        if layout_seed is not None:
            _check_seed(layout_seed, "layout_seed")
        #: the seed of the pinned layout (``None`` until the first reset when none was given)
        self.layout_seed: int | None = None if layout_seed is None else int(layout_seed)
        base = env.unwrapped
        if base.width != base.height:
            raise ValueError(f"MiniGridTask needs a square grid; got {base.width}x{base.height}")
        self.size = int(base.width)
        self.observation_space = gym.spaces.Discrete(self.size * self.size * N_DIRECTIONS)
        self.action_space = gym.spaces.Discrete(3)
        self.layout_id: str | None = None
        if self.layout_seed is not None:  # known now: an agent made on this env records its layout at once
            self._pin()

    def _pin(self) -> None:
        """Draw the layout of ``layout_seed`` (MiniGrid's reset with that seed) and keep its id."""
        self.env.reset(seed=self.layout_seed)
        self.layout_id = "".join(read_layout(self.env.unwrapped))

    def _state(self) -> int:
        base = self.env.unwrapped
        return state_of(base.agent_pos[0], base.agent_pos[1], base.agent_dir, self.size)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[int, dict]:
        if self.layout_seed is None:
            # gymnasium's convention, as MiniGrid's own envs: the first reset's seed chooses the layout
            if seed is not None:
                _check_seed(seed, "reset's seed")
            self.layout_seed = int(seed) if seed is not None else int(np.random.SeedSequence().entropy % (2**31))
        if seed is not None:
            self.action_space.seed(seed)
        self.env.reset(seed=self.layout_seed, options=options)
        if self.layout_id is None:  # the same seed draws the same layout at every reset: read it once
            self.layout_id = "".join(read_layout(self.env.unwrapped))
        return self._state(), {"layout_id": self.layout_id, "layout_seed": self.layout_seed}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict]:
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not one of 0 (left), 1 (right), 2 (forward)")
        _, reward, terminated, truncated, info = self.env.step(int(action))
        info = {**info, "layout_id": self.layout_id, "layout_seed": self.layout_seed,
                "is_success": bool(terminated and reward > 0)}
        return self._state(), float(reward), bool(terminated), bool(truncated), info


def make_minigrid_task(family: str, layout_seed: int | None = None, render_mode: str | None = None) -> MiniGridTask:
    """The entry point of the registered ids ``gan_transfer/<family>-v0``.

    :param family: a key of :data:`~gan_transfer.families.minigrid.MINIGRID_IDS`.
    :param layout_seed: the seed of the pinned layout (``None``: the first ``reset(seed=...)``'s, then pinned).
    :param render_mode: MiniGrid's render mode.
    """
    if family not in MINIGRID_IDS:
        raise ValueError(f"unknown MiniGrid family {family!r}; expected one of {sorted(MINIGRID_IDS)}")
    import minigrid  # noqa: F401  (registers MiniGrid's ids)

    # MiniGrid's bare env: the outer gym.make adds the order enforcing and the env checker once
    return MiniGridTask(gym.make(MINIGRID_IDS[family][0], render_mode=render_mode).unwrapped, layout_seed)
