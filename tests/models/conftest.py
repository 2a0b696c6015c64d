import pytest
import torch


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """The tiny networks here run fastest, and least disturbed by other jobs, on one thread."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
