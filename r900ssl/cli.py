"""Shared plumbing for the ``python -m r900ssl.<name>`` entry points.

Every entry point's primary config has a ``plugins`` key: importable module names that
:func:`friendly_errors` imports before the entry point builds anything, so that code outside the package
registers its objectives, policy heads and encoders (``@OBJECTIVES.register(...)`` runs on import) and a
config can name them. Their config files join the tree with Hydra's ``hydra.searchpath=[file://DIR]``
(docs/extending.md)::

    python -m r900ssl.pretrain plugins=[my_r900] hydra.searchpath=[file://configs] objective=my_byol recipe=my_byol
"""

from __future__ import annotations

import difflib
import functools
import importlib
import os
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import r900ssl.resolvers  # noqa: F401  (registers the configs' OmegaConf resolvers)
from r900ssl.errors import ConfigError, R900Error

# The Hydra config tree ships inside the package (package data), so an installed wheel composes as a checkout does.
CONFIG_DIR = str(Path(__file__).resolve().parent / "configs")


def load_plugins(names: Any) -> list[str]:
    """Import each module named in ``names`` (a module name or a list of them); returns the names.

    A module is found on ``sys.path`` as any import is (``python -m`` puts the current directory first;
    ``PYTHONPATH`` adds others). One that fails to import is a one-line :class:`ConfigError` naming it.
    """
    if names is None:
        return []
    names = [names] if isinstance(names, str) else [str(n) for n in names]
    for name in names:
        try:
            importlib.import_module(name)
        except Exception as err:  # any failure of the user's module is reported the same way
            detail = str(err).splitlines()[0] if str(err) else ""
            raise ConfigError(
                f"plugin {name!r} failed to import: {type(err).__name__}: {detail} (plugins=[...] takes module "
                "names importable from the current directory or PYTHONPATH)"
            ) from err
    return names


#: Where each entry point writes (config key -> "dir" or "file"); checked before the entry point does any work.
OUTPUT_KEYS: dict[str, dict[str, str]] = {
    "shard": {"output": "dir"},
    "generate": {"out": "dir"},
    "evaluate": {"run_dir": "dir"},
    "pretrain": {"run_dir": "dir", "export": "file"},
    "train_policy": {"run_dir": "dir"},
    "collect": {"output": "dir"},
    "study": {"run_dir": "dir"},
    "saliency": {"output": "file"},
}


def one_line(err: BaseException) -> str:
    """One line from an OmegaConf/Hydra error and its causes: the first line of each, the key it names."""
    parts: list[str] = []
    seen: set[int] = set()
    cur: BaseException | None = err
    while cur is not None and id(cur) not in seen:
        seen.add(id(cur))
        msg = getattr(cur, "msg", None) or str(cur)
        first = msg.strip().splitlines()[0].strip() if msg and msg.strip() else ""
        key = getattr(cur, "full_key", None)
        if key and f"'{key}'" not in first and key not in first:
            first = f"{first} (key {key})"
        if first and first != "None" and first not in parts and "$VALUE" not in first and "$KEY" not in first:
            parts.append(first)
        if key:  # an OmegaConf error naming its key says all that its causes would
            break
        cur = cur.__cause__ or cur.__context__
    return "; ".join(parts) or type(err).__name__


def _is_group(key: str) -> bool:
    return "/" in key or (Path(CONFIG_DIR) / key.replace(".", "/")).is_dir()


def _parsed_overrides(overrides: list[str]):
    from hydra.core.override_parser.overrides_parser import OverridesParser

    return OverridesParser.create().parse_overrides(list(overrides))


def _reference_config(config_name: str, overrides) -> Any:
    """The primary config with this run's group choices but none of its value overrides."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    groups = [o.input_line for o in overrides if _is_group(o.key_or_group) and not o.key_or_group.startswith("hydra")]
    # the user's config folders (plugins' groups) must be searched for those choices too; Hydra keeps
    # hydra.* overrides out of the task's, so a running app's search path comes from its HydraConfig
    searchpath = [o.input_line for o in overrides if o.key_or_group == "hydra.searchpath"]
    if not searchpath:
        from hydra.core.hydra_config import HydraConfig

        if HydraConfig.initialized() and HydraConfig.get().searchpath:
            searchpath = [f"hydra.searchpath=[{','.join(HydraConfig.get().searchpath)}]"]
    groups += searchpath
    if GlobalHydra.instance().is_initialized():
        return compose(config_name=config_name, overrides=groups)
    # e.g. a job that a launcher (submitit) runs in a fresh process, outside Hydra's app context
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None):
        return compose(config_name=config_name, overrides=groups)


def _select(cfg: Any, key: str) -> tuple[bool, Any]:
    from omegaconf import OmegaConf

    try:
        node = OmegaConf.select(cfg, key, default=_ABSENT, throw_on_missing=False)
    except Exception:  # noqa: BLE001 - an unresolvable reference value is no reference
        return False, None
    return node is not _ABSENT, node


_ABSENT = object()
_TYPE_NAMES = {bool: "a boolean (true/false)", int: "an integer", float: "a number"}


#: Tables of named entries that a user adds to with ``+table.<name>={...}`` (the study's encoders, policies).
NAMED_ENTRIES = frozenset({"encoders", "policies"})


def check_overrides(cfg: Any, config_name: str, overrides: list[str]) -> None:
    """Refuse ``+key=value`` for keys the primary config does not have (typos such as ``+frames.shard``)
    and values whose type differs from the default's (``n_rollouts=ten``), naming key, value and type."""
    from omegaconf import DictConfig, OmegaConf

    parsed = [o for o in _parsed_overrides(overrides) if not o.key_or_group.startswith("hydra")]
    values = [o for o in parsed if not _is_group(o.key_or_group) and not o.is_delete()]
    if not values:
        return
    ref = _reference_config(config_name, _parsed_overrides(overrides))  # hydra.searchpath included
    added = {o.key_or_group for o in values if o.is_add() and not o.is_force_add()}
    for o in values:
        key = o.key_or_group
        parent, _, leaf = key.rpartition(".")
        exists, default = _select(ref, key)
        if key in added and not exists:
            parent_node = _select(ref, parent)[1] if parent else ref
            if isinstance(parent_node, DictConfig) and (len(parent_node) == 0 or parent in NAMED_ENTRIES
                                                        or parent.rpartition(".")[2] == "kwargs"):
                continue  # a free-form mapping (views: {}, a head's kwargs) or a name -> entry table: any key
            siblings = list(parent_node.keys()) if isinstance(parent_node, DictConfig) else []
            close = difflib.get_close_matches(leaf, [str(s) for s in siblings], n=3, cutoff=0.6)
            hint = (
                "; close matches: " + ", ".join(f"{parent + '.' if parent else ''}{c}" for c in close)
                if close
                else "; known keys there: " + ", ".join(sorted(str(s) for s in siblings))
            )
            raise ConfigError(f"unknown key {key!r} (from {o.input_line}){hint}")
        if not exists or o.is_sweep_override():
            continue
        want = type(default)
        if want not in _TYPE_NAMES:
            continue
        _, got = _select(cfg, key)
        ok = isinstance(got, bool) if want is bool else (
            isinstance(got, (int, float)) and not isinstance(got, bool) and (want is float or isinstance(got, int))
        )
        if not ok and got is not None:
            raise ConfigError(f"{key}={OmegaConf.to_yaml(got).strip() if OmegaConf.is_config(got) else got!r}: "
                              f"expected {_TYPE_NAMES[want]} (default {default!r})")


def check_missing(cfg: Any) -> None:
    """Refuse a run whose required keys (``???`` in the yaml) are unset."""
    from omegaconf import OmegaConf

    missing = sorted(k for k in OmegaConf.missing_keys(cfg) if not k.startswith("hydra"))
    if missing:
        example = " ".join(f"{k}=<value>" for k in missing)
        raise ConfigError(f"missing required option(s) {', '.join(missing)}; set them, e.g. {example}")


def check_writable(path: str | os.PathLike, key: str, kind: str = "dir") -> None:
    """Fail with one line, before any work, when ``path`` (a folder, or a file's folder) cannot be written."""
    target = Path(path)
    if kind == "dir" and target.exists() and not target.is_dir():
        raise ConfigError(f"{key}={str(path)!r} is an existing file, expected a folder")
    if kind == "file" and target.is_dir():
        raise ConfigError(f"{key}={str(path)!r} is a folder, expected a file path")
    folder = target if kind == "dir" else target.parent
    probe = folder
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise ConfigError(f"{key}={str(path)!r} cannot be created: {str(probe)!r} is a file")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ConfigError(f"{key}={str(path)!r} is not writable (no write permission on {str(probe)!r})")


def validate_job(cfg: Any) -> None:
    """The checks every entry point runs on its composed config before any side effect."""
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import DictConfig

    if not isinstance(cfg, DictConfig) or not HydraConfig.initialized():
        return
    hc = HydraConfig.get()
    name = hc.job.config_name
    check_missing(cfg)
    check_overrides(cfg, name, list(hc.overrides.task))
    for key, kind in OUTPUT_KEYS.get(name, {}).items():
        exists, value = _select(cfg, key)
        if exists and value not in (None, ""):
            check_writable(str(value), key, kind)


def friendly_errors(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn an :class:`R900Error` into one line on stderr and exit status 2 (no traceback).

    Before calling ``fn(cfg)`` it imports the modules of ``cfg.plugins`` (:func:`load_plugins`).
    Before ``fn`` runs, the composed config is checked (:func:`validate_job`: required keys, ``+``-added
    keys, value types, writable outputs), so a mistake fails before any side effect. OmegaConf errors (a
    missing or misspelt key read by the code, a value of the wrong type), also those Hydra raises while
    composing, become one line too. Ctrl-C outside training (which saves and stops by itself) prints
    ``interrupted`` and exits 130. Set ``R900_TRACEBACK=1`` to see the traceback anyway. The entry points
    of :data:`HYDRA_RECORD` get their ``.hydra/`` record from :func:`record_hydra_files`, not from Hydra,
    so a run refused by these checks leaves an existing run folder as it was.
    """
    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        from omegaconf.errors import OmegaConfBaseException

        try:
            cfg = args[0] if args else kwargs.get("cfg")
            _snapshot_hydra_record(cfg)
            if cfg is not None and hasattr(cfg, "get"):
                load_plugins(cfg.get("plugins"))
                validate_job(cfg)
            result = fn(*args, **kwargs)
            record_hydra_files()  # an entry point that did not record it at its start: now it has run cleanly
            return result
        except R900Error as err:
            if os.environ.get("R900_TRACEBACK"):
                raise
            print(f"error: {err}", file=sys.stderr)
            sys.exit(2)
        except OmegaConfBaseException as err:
            if os.environ.get("R900_TRACEBACK"):
                raise
            print(f"error: {one_line(err)}", file=sys.stderr)
            sys.exit(2)
        except KeyboardInterrupt:
            if os.environ.get("R900_TRACEBACK"):
                raise
            print("interrupted", file=sys.stderr)
            sys.exit(130)

    return wrapper


# ------------------------------------------------------------------------------------- .hydra/ record
#: Entry points whose run folder keeps Hydra's record of the run in ``.hydra/``. Hydra would write it
#: before the task function runs, i.e. before the checks of :func:`validate_job` and
#: :func:`check_run_folder`, so that a refused run would overwrite the record of the run it was refused
#: for. Their primary configs set ``hydra.output_subdir: null`` and :func:`record_hydra_files` writes the
#: same three files once the run has started cleanly.
HYDRA_RECORD = frozenset({"pretrain", "train_policy", "evaluate", "generate", "collect"})
HYDRA_SUBDIR = ".hydra"  # Hydra's default output_subdir

_HYDRA_RECORD: dict[str, Any] = {}  # this job's record, taken as the task function is called


def _snapshot_hydra_record(cfg: Any) -> None:
    """Keep the three texts Hydra writes to ``.hydra/`` as they are when the task function is called
    (the entry point may change its config afterwards)."""
    from omegaconf import DictConfig, OmegaConf

    _HYDRA_RECORD.clear()
    try:
        from hydra.core.hydra_config import HydraConfig

        if not isinstance(cfg, DictConfig) or not HydraConfig.initialized():
            return
        hc = HydraConfig.get()
        if hc.job.config_name not in HYDRA_RECORD or hc.output_subdir is not None:
            return  # not an entry point with a record, or Hydra writes it itself (hydra.output_subdir=...)
        _HYDRA_RECORD.update(
            folder=Path(hc.runtime.output_dir) / HYDRA_SUBDIR,
            texts={
                "config.yaml": OmegaConf.to_yaml(cfg),  # the job's config, unresolved
                "hydra.yaml": OmegaConf.to_yaml(HydraConfig.instance().cfg),  # the hydra node
                "overrides.yaml": OmegaConf.to_yaml(hc.overrides.task),  # the task's overrides
            },
        )
    except Exception:  # noqa: BLE001 - the record is informative; it never stops a run
        _HYDRA_RECORD.clear()


def record_hydra_files() -> Path | None:
    """Write ``<output dir>/.hydra/{config,hydra,overrides}.yaml`` as Hydra writes them; once per job.

    Called by an entry point of :data:`HYDRA_RECORD` once its run has started cleanly (its checks passed,
    where it writes its own ``config.yaml``), and by :func:`friendly_errors` after a run that did not.
    Files whose text is unchanged are left alone. Returns the folder, or ``None`` when there is nothing to
    record (no entry point running, already recorded, or Hydra records itself)."""
    from r900ssl.io import atomic_write_text

    if not _HYDRA_RECORD:
        return None
    folder, texts = _HYDRA_RECORD["folder"], _HYDRA_RECORD["texts"]
    _HYDRA_RECORD.clear()
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in texts.items():
        path = folder / name
        if not (path.is_file() and path.read_text(encoding="utf-8") == text):
            atomic_write_text(path, text)
    return folder


def _compose_error_types() -> tuple[type[BaseException], ...]:
    from hydra.errors import ConfigCompositionException, MissingConfigException, OverrideParseException
    from omegaconf.errors import OmegaConfBaseException

    return (ConfigCompositionException, MissingConfigException, OverrideParseException, OmegaConfBaseException)


def compose_error_line(err: BaseException) -> str:
    """One line for an error Hydra raises while composing: an unknown group choice lists the choices."""
    from hydra.errors import MissingConfigException

    if isinstance(err, MissingConfigException) and err.options and err.missing_cfg_file:
        group, _, choice = str(err.missing_cfg_file).rpartition("/")
        options = [o for o in err.options if not o.endswith("_schema")]  # the typed configs' schemas are no choice
        return f"unknown {group.replace('/', '.') or 'config'} {choice!r}; choices: {', '.join(options)}"
    return one_line(err)


#: Command-line flags of a Hydra app that take a value, and those that are flags alone.
_HYDRA_VALUE_FLAGS = ("--cfg", "-c", "--package", "-p", "--config-path", "-cp", "--config-name", "-cn",
                      "--config-dir", "-cd", "--experimental-rerun", "--shell-completion", "-sc")  # fmt: skip
_HYDRA_FLAGS = ("--resolve", "--multirun", "-m", "--run", "-r", "--info", "-i", "--hydra-help", "--version")
#: Flags after which the command line is not one job of this config (another config or folder, a rerun, a
#: shell completion): Hydra alone reads those.
_NOT_A_JOB = ("--config-path", "-cp", "--config-name", "-cn", "--config-dir", "-cd", "--experimental-rerun",
              "--shell-completion", "-sc", "--hydra-help", "--version", "--info", "-i")  # fmt: skip


def _command_line_overrides(argv: list[str]) -> tuple[list[str], bool]:
    """(the overrides of a command line, whether it asks for a multirun), Hydra's flags left out."""
    overrides, multirun, skip = [], False, False
    for word in argv:
        if skip:
            skip = False
        elif word in _HYDRA_VALUE_FLAGS:
            skip = True
        elif word.startswith("--") and "=" in word and word.split("=", 1)[0] in _HYDRA_VALUE_FLAGS:
            continue
        elif word in _HYDRA_FLAGS or word.startswith("-"):
            multirun = multirun or word in ("-m", "--multirun")
        else:
            overrides.append(word)
    return overrides, multirun


def _first_of_each_sweep(overrides: list[str]) -> list[str]:
    """A multirun's overrides with every sweep replaced by its first value (one job's composition)."""
    out = []
    for o in _parsed_overrides(overrides):
        if o.is_sweep_override():
            out.append(f"{o.get_key_element()}={next(iter(o.sweep_string_iterator()))}")
        else:
            out.append(o.input_line)
    return out


def precompose(config_name: str, argv: list[str]) -> None:
    """Compose ``config_name`` with a command line's overrides through Hydra's public compose API; a
    mistake there (an unknown group choice, a key the config lacks, a value of the wrong type for a typed
    key, an override Hydra cannot parse) becomes one :class:`ConfigError` line before Hydra starts the
    app, which would print the same error on several lines with exit status 1; so does an output that
    cannot be a folder, which Hydra would meet creating its output folder. A multirun composes its
    first job."""
    from hydra import compose, initialize_config_dir

    try:
        overrides, multirun = _command_line_overrides(argv)
        if multirun:
            overrides = _first_of_each_sweep(overrides)
        with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None):
            cfg = compose(config_name=config_name, overrides=overrides)
    except _compose_error_types() as err:
        raise ConfigError(compose_error_line(err)) from err
    for key, kind in OUTPUT_KEYS.get(config_name, {}).items():  # Hydra creates its output folder first
        exists, value = _select(cfg, key)
        if exists and isinstance(value, str) and value:
            check_writable(value, key, kind)


def entry_point(config_name: str) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """The decorator of every ``python -m r900ssl.<name>``: ``@entry_point("<name>")`` on the task function.

    It is ``hydra.main`` over ``r900ssl/configs/<name>.yaml`` around :func:`friendly_errors`, with two
    things first on the command line: ``--help`` prints :func:`entry_help` (``--hydra-help`` stays
    Hydra's), and the overrides are composed once (:func:`precompose`) so that a mistake is one
    ``error:`` line with exit status 2, as every mistake the task finds. ``HYDRA_FULL_ERROR=1`` or
    ``R900_TRACEBACK=1`` let Hydra report it in full. Called with a config, it runs the task on it."""
    import hydra

    def decorate(task: Callable[..., Any]) -> Callable[..., Any]:
        app = hydra.main(config_path=CONFIG_DIR, config_name=config_name, version_base=None)(friendly_errors(task))

        @functools.wraps(task)
        def main(cfg: Any = None) -> Any:
            if cfg is not None:
                return app(cfg)
            argv = sys.argv[1:]
            if "--help" in argv or "-h" in argv:
                print(entry_help(config_name))
                return None
            flags = {word.split("=", 1)[0] for word in argv if word.startswith("-")}
            if not (os.environ.get("HYDRA_FULL_ERROR") or os.environ.get("R900_TRACEBACK") or flags & set(_NOT_A_JOB)):
                try:
                    precompose(config_name, argv)
                except ConfigError as err:
                    print(f"error: {err}", file=sys.stderr)
                    sys.exit(2)
            return app()

        return main

    return decorate


#: Keys a rerun in an existing run folder may change: how long and how visibly it runs, not what it trains.
RERUN_MAY_CHANGE = (
    "trainer.max_steps",
    "trainer.ckpt_every",
    "trainer.log_every",
    "trainer.progress",
    "trainer.num_workers",
    "trainer.device",
    "device",
    "logger",
    "knn",
    "eval",
    "frames.prefetch_factor",
    "data.num_workers",
)


def _flatten(value: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(value, dict):
        out: dict[str, Any] = {}
        for k, v in value.items():
            out.update(_flatten(v, f"{prefix}{k}."))
        return out or {prefix.rstrip("."): {}}
    return {prefix.rstrip("."): value}


def config_changes(old: Any, new: Any, may_change: tuple[str, ...] = RERUN_MAY_CHANGE) -> list[str]:
    """``key: old -> new`` for every leaf that differs between two plain config dicts, except ``may_change``."""
    a, b = _flatten(old), _flatten(new)
    changed = []
    for key in sorted(set(a) | set(b)):
        if any(key == m or key.startswith(m + ".") for m in may_change):
            continue
        if a.get(key, "<unset>") != b.get(key, "<unset>"):
            changed.append(f"{key}: {a.get(key, '<unset>')!r} -> {b.get(key, '<unset>')!r}")
    return changed


def check_run_folder(run_dir: str | os.PathLike, config: Any, resume: bool = True) -> None:
    """Refuse to continue a run folder whose ``config.yaml`` was written by a run with another config.

    ``config`` is the new run's plain (resolved) config. With ``resume=False`` the folder is started
    afresh and any earlier config is allowed."""
    import yaml

    path = Path(run_dir) / "config.yaml"
    if not resume or not path.is_file():
        return
    try:
        old = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError):
        return
    if not isinstance(old, dict):
        return
    changed = config_changes(old, config)
    if changed:
        shown = "; ".join(changed[:5]) + (f"; and {len(changed) - 5} more" if len(changed) > 5 else "")
        raise ConfigError(
            f"run folder {str(run_dir)!r} holds a run with another config ({shown}); "
            "use a new run_dir, or trainer.resume=false to start it again"
        )


# ------------------------------------------------------------------------------------------ --help
_KEY_LINE = re.compile(r"^(?P<indent> *)(?P<key>[A-Za-z_][\w-]*):(?P<value>[^#]*?)\s*(?:#\s*(?P<comment>.*))?$")
_GROUP_LINE = re.compile(r"^ *- (?P<key>[\w/]+):\s*(?P<value>[^#]*?)\s*(?:#\s*(?P<comment>.*))?$")


def _entry_docstring(name: str) -> str:
    """The docstring of ``python -m r900ssl.<name>``'s module, read without importing it."""
    import ast

    package = Path(__file__).resolve().parent
    for path in (package / name / "__main__.py", package / f"{name}.py"):
        if path.is_file():
            return ast.get_docstring(ast.parse(path.read_text())) or ""
    return ""


def config_keys(name: str) -> list[tuple[str, str, str]]:
    """``(key, default, comment)`` of the primary config's groups, top-level keys and their children
    (one level down), in file order, from ``r900ssl/configs/<name>.yaml``'s one-line comments."""
    path = Path(CONFIG_DIR) / f"{name}.yaml"
    rows: list[tuple[str, str, str]] = []
    parent: str | None = None
    section: str | None = None
    for line in path.read_text().splitlines():
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        group = _GROUP_LINE.match(line)
        if section == "defaults" and group:
            key = group["key"]
            if not key.startswith(("override", "hydra")) and key != "_self_":
                rows.append((key, group["value"] or "", group["comment"] or ""))
            continue
        m = _KEY_LINE.match(line)
        if not m:
            continue
        depth = len(m["indent"])
        if depth == 0:
            section = m["key"]
            parent = m["key"]
            if section in ("defaults", "hydra"):
                continue
            rows.append((m["key"], m["value"].strip(), m["comment"] or ""))
        elif depth == 2 and parent not in ("defaults", "hydra") and parent is not None:
            rows.append((f"{parent}.{m['key']}", m["value"].strip(), m["comment"] or ""))
    return rows


def entry_help(name: str) -> str:
    """``--help`` of ``python -m r900ssl.<name>``: usage, what it does and writes (its docstring), the main
    keys with their defaults and one-line comments (its primary config), and an example."""
    doc = _entry_docstring(name)
    plain = doc.replace("``", "`")
    examples = re.findall(r"(?:^|`|\s)((?:python|torchrun) [^`\n]*-m r900ssl\.[^`\n#]*)", doc)
    example = examples[0].strip() if examples else f"python -m r900ssl.{name}"
    keys = config_keys(name)
    width = min(34, max((len(k) + len(v) + 3 for k, v, _ in keys), default=0))
    lines = [f"usage: python -m r900ssl.{name} [key=value ...] [group=choice ...] [--cfg job] [-m]", "", plain, ""]
    outputs = OUTPUT_KEYS.get(name, {})
    if outputs:
        comments = {k: c for k, _, c in keys}
        lines.append("Writes:")
        lines += [f"  {k}: {comments.get(k, '')}".rstrip() for k in outputs]
        lines.append("")
    lines.append("Main keys (default  # what it is for):")
    for key, value, comment in keys:
        left = f"  {key}: {value}" if value else f"  {key}:"
        lines.append(f"{left:<{width + 2}}  # {comment}" if comment else left)
    lines += [
        "",
        f"Example: {example}",
        "",
        f"Every key: python -m r900ssl.{name} --cfg job (the composed config); r900ssl/configs/{name}.yaml has the rest.",
    ]
    return "\n".join(lines)
