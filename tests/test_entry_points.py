"""Every ``python -m r900ssl.<name>`` is a Hydra main whose primary config is ``r900ssl/configs/<name>.yaml``."""

import ast
from pathlib import Path

import pytest

import r900ssl
from r900ssl.cli import CONFIG_DIR

PACKAGE = Path(r900ssl.__file__).parent


def _hydra_config_names(path: Path) -> list[str]:
    """The config names of the ``@entry_point("<name>")`` functions of a module."""
    names = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.FunctionDef):
            for dec in node.decorator_list:
                if isinstance(dec, ast.Call) and getattr(dec.func, "id", None) == "entry_point":
                    names += [a.value for a in dec.args if isinstance(a, ast.Constant)]
    return names


def test_each_entry_point_has_its_own_primary_config_and_is_thin():
    entries = {p.stem: p for p in PACKAGE.glob("*.py") if _hydra_config_names(p)}
    entries.update({p.parent.name: p for p in PACKAGE.glob("*/__main__.py")})
    assert {"generate", "collect_report", "collect", "study", "saliency", "evaluate", "train_policy", "export"} <= set(
        entries
    )
    for name, path in entries.items():
        assert _hydra_config_names(path) == [name], path
        assert (Path(CONFIG_DIR) / f"{name}.yaml").is_file(), name
    # Package code holds the work: a wrapper defines no functions besides its Hydra main.
    for name in ("generate", "collect_report", "collect", "study", "saliency", "evaluate", "train_policy", "export"):
        tree = ast.parse(entries[name].read_text())
        defs = [n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))]
        assert defs == ["main"], (name, defs)
    # No module below the top level is a Hydra main: ``python -m r900ssl.sim.generate`` only calls
    # ``r900ssl.generate.main``.
    nested = [p for p in PACKAGE.glob("*/**/*.py") if p.name != "__main__.py" and _hydra_config_names(p)]
    assert not nested, nested


def _entry_points() -> list[str]:
    names = [p.stem for p in PACKAGE.glob("*.py") if _hydra_config_names(p)]
    return sorted(names + [p.parent.name for p in PACKAGE.glob("*/__main__.py")])


@pytest.mark.parametrize("name", _entry_points())
def test_help_prints_usage_outputs_keys_with_comments_and_an_example(name, tmp_path):
    import os
    import subprocess
    import sys

    from r900ssl.cli import OUTPUT_KEYS, config_keys

    out = subprocess.run(
        [sys.executable, "-m", f"r900ssl.{name}", "--help"],
        capture_output=True, text=True, timeout=120, check=False, cwd=tmp_path,
        env=dict(os.environ, OMP_NUM_THREADS="1"),
    )
    assert out.returncode == 0, out.stderr
    text = out.stdout
    assert text.startswith(f"usage: python -m r900ssl.{name} ")
    assert "\nExample: " in text and f"-m r900ssl.{name}" in text.split("\nExample: ")[1].splitlines()[0]
    for key in OUTPUT_KEYS.get(name, {}):
        assert f"\n  {key}: " in text.split("Writes:")[1], key
    commented = [(k, c) for k, _, c in config_keys(name) if c]
    assert commented, name
    for key, comment in commented:
        assert any(line.startswith(f"  {key}:") and line.endswith(f"# {comment}") for line in text.splitlines()), key
    assert "$CONFIG" not in text and "== Config ==" not in text  # not Hydra's raw dump
    assert not any(tmp_path.iterdir())  # --help writes nothing
