"""One fixture for the torch-heavy test folders (their conftests import it)."""

import pytest

try:
    import torch
except ImportError:  # the onboard selection (Python 3.8, no torch) runs their torch-free tests
    torch = None


@pytest.fixture(autouse=True)
def one_torch_thread():
    """Two cores are shared by many test runs: keep torch to one thread (and restore it)."""
    if torch is None:
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
