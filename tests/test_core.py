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


def test_test_modules_are_named_by_their_path():
    # Test files in different folders may share a basename (tests/collect/test_report.py and
    # tests/study/test_report.py): pytest imports each under its dotted path, never under the bare basename.
    import importlib
    from pathlib import Path

    assert __name__ == "tests.test_core"
    here = Path(__file__).parent
    collect = importlib.import_module("tests.collect.test_report")
    study = importlib.import_module("tests.study.test_report")
    assert Path(collect.__file__) == here / "collect" / "test_report.py"
    assert Path(study.__file__) == here / "study" / "test_report.py"
    assert "test_report" not in sys.modules
