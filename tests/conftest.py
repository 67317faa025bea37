"""Suite-wide setup: the workbench's BLAS threading policy (workbench/threads.py).

The commands apply it before their work; the tests run the same computations
in-process, so they run under the same policy (through threadpoolctl, no
environment variable): with OpenBLAS's default of one thread per core, a
loaded 2-core machine runs some of them twenty times slower.
"""

import pytest

from workbench import threads


@pytest.fixture(scope="session", autouse=True)
def _blas_policy():
    threads.apply()
    yield
