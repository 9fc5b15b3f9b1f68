"""posecnn tests: one torch thread (the machine's 2 cores are shared; small tensors gain nothing from more)."""

import pytest
import torch
from tests.helpers.posecnn_tiny import TINY_NET, own_root_fixture, tiny_root_fixture


@pytest.fixture(autouse=True, scope="session")
def _one_torch_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


tiny_root = pytest.fixture(scope="session", name="tiny_root")(tiny_root_fixture)
own_root = pytest.fixture(scope="session", name="own_root")(own_root_fixture)


@pytest.fixture()
def tiny_config():
    """A function (data, out, **changes) -> TrainConfig of a tiny network on the tiny root."""
    from posecnn.dataset import DataConfig
    from posecnn.train import TrainConfig

    def make(data, out, **kw):
        base = dict(data=str(data), out=str(out), network_overrides=TINY_NET, steps=6, batch_size=2,
                    checkpoint_every=3, val_frames=2, lr=0.01, data_config=DataConfig(model_points=32, max_objects=4))
        base.update(kw)
        return TrainConfig(**base)

    return make
