import numpy as np
import pytest
import warp as wp

from jellywarp.devices import quiet_warp

quiet_warp()
wp.init()

DEVICES = ["cpu"] + [str(d) for d in wp.get_cuda_devices()]


def pytest_generate_tests(metafunc):
    """Every test that takes ``device`` runs once per available Warp device."""
    if "device" in metafunc.fixturenames:
        metafunc.parametrize("device", DEVICES)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
