import subprocess
import sys

import pytest

import mgnav
from mgnav.errors import InvalidInputError, MGNavError


def test_version_and_errors():
    assert isinstance(mgnav.__version__, str) and mgnav.__version__
    assert issubclass(InvalidInputError, MGNavError) and issubclass(InvalidInputError, ValueError)


@pytest.mark.slow
def test_cli_help_runs():
    out = subprocess.run([sys.executable, "-m", "mgnav.cli", "--help"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "mgnav" in out.stdout
