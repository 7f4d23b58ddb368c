"""Every ``python -m r900ssl...`` command in README.md and docs/*.md composes: its overrides parse, its
config groups and keys exist, its ``+`` keys are known and its values have the defaults' types.

Commands are read as the shell reads them (``shlex``: quotes, ``\\`` continuations, ``#`` comments);
placeholders such as ``<dir>`` or ``...`` are replaced by a stand-in value, a group choice by the group's
first option; ``-m`` sweeps are composed once per swept value. Composition uses Hydra's compose API and
the same override checks as the entry points (:func:`r900ssl.cli.check_overrides`)."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

import r900ssl.engine.trainer  # noqa: F401  (registers the structured config trainer/schema, as pretrain does)
from r900ssl.cli import CONFIG_DIR, check_overrides

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
ALIASES = {"sim.generate": "generate"}  # modules that only call another entry point's main
PLACEHOLDER = re.compile(r"<[^>]*>|\.\.\.|^(N|PATH|DIR|FILE)$")
STAND_INS = {"int": "2", "path": "/tmp/r900ssl-docs-placeholder"}


def _commands() -> list[tuple[str, str]]:
    """``(where, command)`` for each ``python -m r900ssl.`` command: fenced code lines (with their
    continuations) and inline code spans."""
    found = []
    for doc in DOCS:
        text = doc.read_text()
        lines = text.splitlines()
        fenced = False
        i = 0
        while i < len(lines):
            line = lines[i]
            if line.strip().startswith("```"):
                fenced = not fenced
            elif fenced and line.strip().startswith("python -m r900ssl"):
                cmd, n = line.strip(), i
                while cmd.endswith("\\") and n + 1 < len(lines):
                    n += 1
                    cmd = cmd[:-1] + " " + lines[n].strip()
                found.append((f"{doc.name}:{i + 1}", cmd))
                i = n
            elif not fenced:
                for span in re.findall(r"`(python -m r900ssl[^`]*)`", line):
                    found.append((f"{doc.name}:{i + 1}", span))
            i += 1
    return found


def _is_group(key: str) -> bool:
    return "/" in key or (Path(CONFIG_DIR) / key.lstrip("+~").replace(".", "/")).is_dir()


def _first_choice(group: str) -> str:
    return min(p.stem for p in (Path(CONFIG_DIR) / group.lstrip("+~")).glob("*.yaml"))


def _prepare(command: str) -> tuple[str, list[list[str]]] | None:
    """(config name, override lists to compose) or None for a command that is not an entry-point run."""
    words = shlex.split(command, comments=True)
    if words[:2] != ["python", "-m"] or not words[2].startswith("r900ssl."):
        return None
    module = words[2].removeprefix("r900ssl.")
    name = ALIASES.get(module, module)
    if not (Path(CONFIG_DIR) / f"{name}.yaml").is_file():
        return None
    args, multirun, skip = [], False, False
    for word in words[3:]:
        if skip:
            skip = False
            continue
        if word in ("-m", "--multirun"):
            multirun = True
        elif word in ("--cfg", "-c", "--package", "-p", "--info"):
            skip = word != "--info"
        elif word.startswith("-"):
            continue  # --help, --resolve, ...
        elif "=" in word:
            key, value = word.split("=", 1)
            if PLACEHOLDER.search(value):
                if _is_group(key):
                    value = _first_choice(key)
                elif re.fullmatch(r"N|\d+", value) or key.endswith(("episodes", "steps", "rollouts", "workers")):
                    value = STAND_INS["int"]
                else:
                    value = STAND_INS["path"]
            args.append(f"{key}={value}")
        else:
            return None  # a bare word (a shell placeholder or a pipe): not something to compose
    if not multirun:
        return name, [args]
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parsed = OverridesParser.create().parse_overrides(args)
    firsts = [
        f"{o.get_key_element()}={next(iter(o.sweep_string_iterator()))}" if o.is_sweep_override() else o.input_line
        for o in parsed
    ]
    runs = [firsts]
    for i, o in enumerate(parsed):
        if o.is_sweep_override():
            for value in list(o.sweep_string_iterator())[1:]:
                runs.append([*firsts[:i], f"{o.get_key_element()}={value}", *firsts[i + 1 :]])
    return name, runs


COMMANDS = _commands()


def test_the_docs_hold_commands_of_every_kind():
    names = {(_prepare(c) or ("",))[0] for _, c in COMMANDS}
    assert {"pretrain", "shard", "generate", "train_policy", "evaluate", "saliency"} <= names, names
    assert any("{000000..000127}" in c for _, c in COMMANDS)


# Pages whose commands run from another folder (the one the page says to run them from).
WORKING_DIRS = {"extending.md": ROOT / "docs" / "examples" / "extending"}


@pytest.mark.parametrize(("where", "command"), COMMANDS, ids=[w for w, _ in COMMANDS])
def test_documented_command_composes(where, command, monkeypatch):
    prepared = _prepare(command)
    if prepared is None:
        pytest.skip("not an entry-point run")
    name, runs = prepared
    page = where.split(":")[0]
    if page in WORKING_DIRS:  # relative paths such as hydra.searchpath=[file://configs] resolve there
        monkeypatch.chdir(WORKING_DIRS[page])
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None):
        for overrides in runs:
            cfg = compose(config_name=name, overrides=overrides)
            check_overrides(cfg, name, overrides)


RUN_FOLDER_PATH = re.compile(r"runs/(pretrain|policy)/([\w./-]+?)/(encoder|policy)\.pt")


def _documented_run_folders() -> list[tuple[str, str, str]]:
    """``(where, kind, folder)`` of every ``runs/pretrain/<folder>/encoder.pt`` and
    ``runs/policy/<folder>/policy.pt`` the docs name."""
    found = []
    for doc in DOCS:
        for n, line in enumerate(doc.read_text().splitlines(), 1):
            found += [(f"{doc.name}:{n}", m[1], m[2]) for m in RUN_FOLDER_PATH.finditer(line)]
    return found


def _policy_run_names() -> set[str]:
    """Every train_policy run name (``<policy>_<encoder>``) a policy and encoder choice give."""
    groups = Path(CONFIG_DIR)
    names = set()
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None):
        for policy in sorted(p.stem for p in (groups / "policy").glob("*.yaml")):
            for encoder in [None, *sorted(p.stem for p in (groups / "encoder").glob("*.yaml"))]:
                overrides = [f"policy={policy}", "data.episodes=x", "run_dir=x"]
                overrides += [f"encoder={encoder}"] if encoder else []
                cfg = compose(config_name="train_policy", overrides=overrides)
                names.add(str(cfg.name))
    return names


def test_documented_run_folders_are_the_ones_the_entry_points_make():
    """A documented ``runs/pretrain/<experiment>-<trainer>/encoder.pt`` (``multirun/<i>_`` under ``-m``)
    or ``runs/policy/<policy>_<encoder>/policy.pt`` is a folder that a run without ``run_dir=`` writes."""
    found = _documented_run_folders()
    assert {kind for _, kind, _ in found} == {"pretrain", "policy"}, found
    groups = Path(CONFIG_DIR)
    experiments = {p.stem for p in (groups / "experiment").glob("*.yaml")}
    trainers = {p.stem for p in (groups / "trainer").glob("*.yaml")}
    policy_names = _policy_run_names()
    wrong = []
    for where, kind, folder in found:
        if kind == "pretrain":
            m = re.fullmatch(r"(?:multirun/\d+_)?(\w+)-(\w+)", folder)
            ok = bool(m) and m[1] in experiments and m[2] in trainers
        else:
            ok = folder in policy_names
        if not ok:
            wrong.append(f"{where}: runs/{kind}/{folder}")
    assert wrong == []


SCRIPT_COMMAND = re.compile(r"python (scripts/(\w+)\.py(?: [^`\n]*)?)")


def _script_commands() -> list[tuple[str, str, list[str]]]:
    """``(where, script, arguments)`` of every ``python scripts/<name>.py ...`` command in README.md, docs/
    and the scripts' own docstrings (one line each; the scripts' usage examples are one-liners)."""
    found = []
    for doc in [*DOCS, *sorted((ROOT / "scripts").glob("*.py"))]:
        for n, line in enumerate(doc.read_text().splitlines(), 1):
            for m in SCRIPT_COMMAND.finditer(line):
                found.append((f"{doc.name}:{n}", m[2], shlex.split(m[1], comments=True)[1:]))
    return found


SCRIPT_COMMANDS = _script_commands()


def test_the_docs_show_every_diagnostic_script():
    assert {s for _, s, _ in SCRIPT_COMMANDS} >= {"probe_localisation", "trace_rollout", "privileged_bc"}


@pytest.mark.parametrize(("where", "script", "arguments"), SCRIPT_COMMANDS, ids=[w for w, _, _ in SCRIPT_COMMANDS])
def test_documented_script_command_parses(where, script, arguments):
    """The script's own argument parser takes the documented arguments (names, choices and types)."""
    from tests._helpers.scripts import load_script

    load_script(script).parser().parse_args(arguments)


def _slug(heading: str) -> str:
    """The anchor GitHub gives a heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _anchors(page: Path) -> set[str]:
    anchors, fenced = set(), False
    for line in page.read_text().splitlines():
        if line.strip().startswith("```"):
            fenced = not fenced
        elif not fenced and re.match(r"#+ ", line):
            anchors.add(_slug(line.lstrip("#")))
    return anchors


def test_every_link_between_the_docs_resolves():
    """A relative link in README.md or docs/ names a file that exists and, with ``#``, a heading it has."""
    broken = []
    for page in DOCS:
        for target in re.findall(r"\]\(([^)\s]+)\)", page.read_text()):
            if target.startswith(("http://", "https://", "mailto:")):
                continue
            path, _, anchor = target.partition("#")
            linked = (page.parent / path) if path else page
            if not linked.exists():
                broken.append(f"{page.name}: {target} (no such file)")
            elif anchor and linked.suffix == ".md" and anchor not in _anchors(linked):
                broken.append(f"{page.name}: {target} (no such heading)")
    assert broken == []
