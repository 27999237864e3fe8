"""One-token changes to the algorithms must fail a test: the tolerant identity tests still catch a changed algorithm.

Each mutation changes one token of the package in a temporary copy of the repository (the TD step of the
lockstep engine, the belief planner's Bellman backup, the Policy GAN's generator label), then runs the test
that should catch it there (the TD step's by an optimistic run: the vanilla cases' runs reach no goal within
their small budgets, so their tables stay zero whatever the TD step does).
``python benchmarks/check_mutations.py`` prints one line per mutation and exits 1 if a mutation survived (its
test passed). Nothing in the working tree is changed.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: (name, file, the text, its one-token change, the pytest selection that must fail)
MUTATIONS = (
    ("TD step: + -> -", "gan_transfer/engine/step_kernels.py", "q_sa = q_sa + learning_rate * (target - q_sa)",
     "q_sa = q_sa - learning_rate * (target - q_sa)",
     "tests/test_family_rows_identity.py::test_results_match_the_recording[maps-optimistic]"),
    ("belief planner: += -> -=", "gan_transfer/engine/belief_planner.py",
     "gain += gamma * value[next_states[s, a, j, k]]", "gain -= gamma * value[next_states[s, a, j, k]]",
     "tests/test_family_rows_identity.py::test_results_match_the_recording[lava-belief_planner]"),
    ("Policy GAN loss: generator label ones -> zeros", "gan_transfer/prior/policy_gan.py",
     "torch.zeros(b, device=dev)]),\n                              torch.ones(b, device=dev))",
     "torch.zeros(b, device=dev)]),\n                              torch.zeros(b, device=dev))",
     "tests/test_trainer.py::test_short_runs_match_the_reference_values[policy_gan]"),
)


def run(name: str, rel: str, old: str, new: str, selection: str) -> bool:
    """Apply one mutation in a copy and run its test; ``True`` when the test failed (the mutation was caught)."""
    with tempfile.TemporaryDirectory(prefix="gt-mutation-") as tmp:
        copy = Path(tmp) / "repo"
        shutil.copytree(ROOT, copy, ignore=shutil.ignore_patterns(".venv", ".git", "runs", "build", "__pycache__",
                                                                 "results"))
        path = copy / rel
        text = path.read_text()
        if text.count(old) != 1:
            raise SystemExit(f"{name}: the text to change is not found once in {rel}; update this script")
        path.write_text(text.replace(old, new))
        env = {**os.environ, "PYTHONPATH": str(copy)}
        proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", selection],
                              cwd=copy, env=env, capture_output=True, text=True)
        return proc.returncode != 0


def main() -> int:
    survived = 0
    for name, rel, old, new, selection in MUTATIONS:
        caught = run(name, rel, old, new, selection)
        survived += not caught
        print(f"{'caught  ' if caught else 'SURVIVED'} {name} ({rel}): {selection}")
    return 1 if survived else 0


if __name__ == "__main__":
    sys.exit(main())
