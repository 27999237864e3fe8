"""A task family written as a user would write one: FrozenLake maps whose holes come in lakes.

The rules (slip, rewards, step limit), the knowledge rule and the env are FrozenLake's; only the generator
differs. On sizes 4, 6 and 8, lakes are added until the map holds as many holes as the share of
``generate_map``'s maps at that size (measured after its connectivity rejection, 50,000 draws): each lake
starts on a random tile that is not S or G and grows by random 4-neighbour steps to a size drawn uniformly
from 2 to 5 (2 to 3 on 4x4), the last one stopping where the share is reached; a map whose S and G are not
connected is redrawn. Run it through the contract, end to end (or run this file to print a few maps):

    python -m gan_transfer.families.check --family examples/clustered_lake.py:ClusteredLake --size 6
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gan_transfer.envs.maps import is_valid_map
from gan_transfer.families.base import Layout
from gan_transfer.families.frozen_lake import FrozenLakeFamily

#: mean share of holes among all tiles of ``generate_map(size)``'s maps (p = 0.8, thesis schedule)
HOLE_SHARE = {4: 0.15227, 6: 0.17263, 8: 0.18108}
#: largest lake per size (the smallest is 2)
MAX_LAKE = {4: 3, 6: 5, 8: 5}
STEPS = ((1, 0), (-1, 0), (0, 1), (0, -1))


class ClusteredLake(FrozenLakeFamily):
    """FrozenLake maps whose holes come in lakes (sizes 4, 6, 8)."""

    name = "ClusteredLake"
    sizes = (4, 6, 8)
    version = 1  # bump it when the generator, FrozenLake's rules or clustered_lake_sampler.py change

    def generate(self, size: int, seed: int | Sequence[int]) -> Layout:
        size = self.check_size(size)
        rng = np.random.default_rng(seed)
        while True:
            rows = self._draw(size, rng)
            if is_valid_map(rows):
                return rows

    def conditional_sampler(self, size: int):  # sequential importance resampling: clustered_lake_sampler.py
        import runpy
        path = __file__.replace("clustered_lake.py", "clustered_lake_sampler.py")
        return runpy.run_path(path)["LakeSampler"](self, self.check_size(size), HOLE_SHARE[size], MAX_LAKE[size])

    @staticmethod
    def _draw(size: int, rng: np.random.Generator) -> Layout:
        # the hole count: the share's expected value, rounded up or down at random
        share = HOLE_SHARE[size] * size * size
        target = int(share) + int(rng.random() < share - int(share))
        board = np.full((size, size), "F")
        board[0, 0], board[-1, -1] = "S", "G"
        holes = 0
        while holes < target:
            r, c = rng.integers(size, size=2)
            if board[r, c] in "SG":
                continue
            lake = int(rng.integers(2, MAX_LAKE[size] + 1))
            grown = 0
            for _ in range(50 * lake):  # a walk that cannot grow (hemmed in by S, G, its own holes) stops
                if board[r, c] == "F":
                    board[r, c] = "H"
                    holes, grown = holes + 1, grown + 1
                if grown == lake or holes == target:
                    break
                dr, dc = STEPS[rng.integers(4)]
                if 0 <= r + dr < size and 0 <= c + dc < size and board[r + dr, c + dc] not in "SG":
                    r, c = r + dr, c + dc
        return tuple("".join(row) for row in board)


if __name__ == "__main__":
    family = ClusteredLake()
    for layout in family.layout_set(8, "train", 3):
        print("\n".join(layout), end="\n\n")
