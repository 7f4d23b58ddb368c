import pytest
from hydra import compose, initialize_config_dir

from r900ssl.cli import CONFIG_DIR


@pytest.fixture
def compose_pretrain():
    """compose("pretrain", overrides) with the repository's configs (no Hydra app, no output dir)."""

    def _compose(*overrides: str):
        with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None):
            return compose("pretrain", overrides=list(overrides))

    return _compose
