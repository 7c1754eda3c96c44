import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from vaserender.core.genotype import Genotypes  # noqa: E402


def make(x, breaks=(0, 0, 0)) -> Genotypes:
    """One genotype from plain lists."""
    return Genotypes(x=np.array([x], dtype=float), breaks=np.array([breaks]))


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
