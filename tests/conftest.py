"""Shared pytest fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

from gazeintent.apps.data_paths import shared_data_dir


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The real recordings in ``../shared/data``; skips the test when they are absent."""
    d = shared_data_dir()
    if d is None:
        pytest.skip("real recordings not available: $GAZEINTENT_DATA is unset and ../shared/data beside the checkout is absent")
    return d
