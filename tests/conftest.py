import numpy as np
import pytest

from dynmod_drake.models import ARM3_SDF, UR10_URDF, load_plant


@pytest.fixture(scope="session")
def arm3():
    return load_plant(ARM3_SDF)


@pytest.fixture(scope="session")
def ur10():
    return load_plant(UR10_URDF)


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)
