"""Installation of the gan-transfer distribution."""

import re
import warnings
from pathlib import Path

from setuptools import find_packages, setup

HERE = Path(__file__).parent
PRETRAINED = "gan_transfer.prior.pretrained"
# setuptools prints this notice for every editable install of a flat layout (a folder named like the
# package in the working directory would shadow it); it is information, not a problem of this package
warnings.filterwarnings("ignore", message="Editable installation", module="setuptools")
VERSION = re.search(r'__version__ = "([^"]+)"', (HERE / "gan_transfer" / "version.py").read_text()).group(1)

setup(
    name="gan-transfer",
    version=VERSION,
    description="Transfer learning in reinforcement learning with generative adversarial networks (FrozenLake)",
    long_description=(HERE / "README.md").read_text(),
    long_description_content_type="text/markdown",
    license_expression="MIT",  # SPDX (see LICENSE); a license classifier is deprecated
    license_files=["LICENSE"],
    # the shipped priors live in a data-only folder (no __init__.py), listed so that setuptools installs it
    packages=[*find_packages(include=["gan_transfer", "gan_transfer.*"]), PRETRAINED],
    # the tuned baselines' record (gan-transfer tune-baselines), read by the benchmark's *_sized rows
    package_data={PRETRAINED: ["*.json", "*.safetensors", "README.md"], "gan_transfer.benchmark": ["*.json"],
                  "gan_transfer.families": ["*.json"]},
    python_requires=">=3.11",
    install_requires=[
        # 1.3: toy-text's renderer is pygame-ce, as minigrid's (pip must never mix pygame with pygame-ce)
        "gymnasium[toy-text]>=1.3",
        "minigrid==3.3.0",  # pinned: the MiniGrid families' layout sets are its generator's draws
        "stable-baselines3>=2.3",
        "torch>=2.3",
        "numpy>=1.24",
        "numba>=0.59",
        "scipy>=1.10",
        "tensorboard>=2.12",
        "safetensors>=0.4",
        "matplotlib>=3.7",
        "tqdm>=4.64",
        "rich>=13",
    ],
    extras_require={
        "tests": ["pytest>=7.4", "pytest-xdist>=3.5", "ruff>=0.5", "scikit-learn>=1.3"],
        "docs": ["sphinx>=8.0"],  # the API reference and guide in docs/ (make docs)
        "distributed": ["ray>=2.9"],
        "mixture": ["scikit-learn>=1.3"],
    },
    entry_points={"console_scripts": ["gan-transfer=gan_transfer.cli:main"]},
    classifiers=[
        "Programming Language :: Python :: 3",
        "Topic :: Scientific/Engineering :: Artificial Intelligence",
    ],
)
