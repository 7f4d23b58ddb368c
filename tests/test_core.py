import subprocess
import sys

import pytest

from r900ssl.errors import ConfigError
from r900ssl.registry import Registry


def test_registry_unknown_name_lists_choices():
    reg = Registry("encoder")
    reg.register("resnet18")(lambda: "r18")
    reg.register("vit_small")(lambda: "vits")
    assert reg.build("resnet18") == "r18"
    with pytest.raises(ConfigError) as err:
        reg.get("vit_smal")
    assert str(err.value) == "unknown encoder 'vit_smal'; choices: resnet18, vit_small"


def test_registry_refuses_double_registration():
    reg = Registry("objective")
    reg.register("moco")(lambda: 1)
    with pytest.raises(ValueError, match="registered twice"):
        reg.register("moco")(lambda: 2)


def test_friendly_errors_prints_one_line_and_exits_2():
    code = (
        "from r900ssl.cli import friendly_errors\n"
        "from r900ssl.errors import DataError\n"
        "@friendly_errors\n"
        "def main():\n"
        "    raise DataError('episode ep_3: actions has shape (10, 4), expected (n, 5)')\n"
        "main()\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip() == "error: episode ep_3: actions has shape (10, 4), expected (n, 5)"


def test_test_module_basenames_are_unique():
    # pytest imports rootless test modules by basename: two test_x.py in different folders collide.
    from collections import Counter
    from pathlib import Path

    tests = Path(__file__).parent
    names = Counter(
        p.name for p in tests.rglob("test_*.py") if not (p.parent / "__init__.py").exists()
    )
    assert [n for n, c in names.items() if c > 1] == []
