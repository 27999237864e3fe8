"""What every prior over Q-tables shares: its map size and the checks on the tables handed to it."""

from __future__ import annotations

import numpy as np

from gan_transfer.envs.model import N_ACTIONS


class TablePrior:
    """Base of the priors (GAN, conditional GAN, Gaussian mixture): size checks and table validation.

    Subclasses set ``size`` and ``n_states``; ``_label`` names the prior in error messages.
    """

    size: int
    n_states: int
    _label = "prior"

    def check_fits(self, n_states: int) -> None:
        """Raise a ValueError unless the prior's tables have ``n_states`` states."""
        if int(n_states) != self.n_states:
            raise ValueError(
                f"the {self._label} is for {self.size}x{self.size} maps ({self.n_states} states), "
                f"but the environment has {n_states} states"
            )

    def _check_tables(self, q: np.ndarray, name: str = "Q-tables") -> np.ndarray:
        """``q`` as float64 ``[..., n_states, 4]``, finite, or a ValueError naming the problem."""
        q = np.asarray(q, dtype=np.float64)
        if q.ndim < 2 or q.shape[-2:] != (self.n_states, N_ACTIONS):
            raise ValueError(f"{name} have shape {q.shape}; expected (..., {self.n_states}, {N_ACTIONS})")
        if not np.all(np.isfinite(q)):
            raise ValueError(f"{name} contain NaN or infinite values")
        return q
