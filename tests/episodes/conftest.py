"""Session fixtures of the NBV episode tests."""

import pytest


@pytest.fixture(scope="session")
def plant_cache_dir(tmp_path_factory):
    """One plant-mesh cache for the whole test session (the test scene's plants are generated once)."""
    return tmp_path_factory.mktemp("plant-cache")
