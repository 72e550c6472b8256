"""Every row of the README's bad-input table (scripts/bad_inputs.py): a clear error, a non-zero exit, no run."""

import sys

import pytest

from conftest import REPO, assert_clear_error

sys.path.insert(0, str(REPO / "scripts"))
from bad_inputs import BAD_INPUTS  # noqa: E402


@pytest.mark.parametrize("script, flags, fragment", BAD_INPUTS, ids=[" ".join([s, *f]) for s, f, _ in BAD_INPUTS])
def test_bad_input_stops_with_a_clear_error_and_writes_nothing(script, flags, fragment, tmp_path, monkeypatch, capsys):
    assert_clear_error(script, flags, fragment, tmp_path, monkeypatch, capsys)
