"""ament_pep257 docstring conventions over the package."""

import os

from ament_pep257.main import main
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PATHS = [os.path.join(ROOT, p) for p in ('quad_attitude_sim', 'benchmarks', 'test', 'examples')]


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    assert main(argv=PATHS) == 0, 'Found code style errors / warnings'
