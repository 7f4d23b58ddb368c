"""User mistakes at the entry points: one ``error:`` line, exit status 2, nothing written or changed."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from r900ssl.cli import check_run_folder, check_writable, config_changes, one_line
from r900ssl.errors import ConfigError


def _run(tmp_path, name, *overrides):
    env = dict(os.environ, OMP_NUM_THREADS="1", WANDB_MODE="disabled")
    env.pop("R900_TRACEBACK", None)
    env.pop("HYDRA_FULL_ERROR", None)
    return subprocess.run(
        [sys.executable, "-m", f"r900ssl.{name}", *overrides],
        capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300, check=False,
    )


def _one_error_line(proc) -> str:
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert "Traceback" not in proc.stdout + proc.stderr
    return lines[0]


SMOKE = ("+experiment=moco_vits", "trainer=cpu_smoke")


@pytest.mark.parametrize(
    ("override", "words"),
    [
        ("trainer.lr=abc", ("trainer.lr", "'abc'", "Float")),
        ("trainer.max_steps=ten", ("trainer.max_steps", "'ten'", "Integer")),
        ("+frames.shard=somewhere", ("unknown key 'frames.shard'", "frames.shards")),
        ("frames.shard=somewhere", ("frames.shard",)),
        ("seed=abc", ("seed", "'abc'")),
        ("knn.k=many", ("knn.k", "'many'", "integer")),
        # a brace pattern the shell passed on without quotes around it: Hydra cannot parse it
        ("frames.shards=/data/shards/frames-{000000..000127}.tar", ("mismatched input '{'",)),
    ],
)
def test_a_bad_pretrain_override_is_one_line_and_the_run_folder_is_untouched(tmp_path, override, words):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "config.yaml").write_text("finished: true\n")
    line = _one_error_line(_run(tmp_path, "pretrain", *SMOKE, override, f"run_dir={run_dir}"))
    assert all(w in line for w in words), line
    assert sorted(p.name for p in run_dir.iterdir()) == ["config.yaml"]  # not even Hydra's .hydra/
    assert (run_dir / "config.yaml").read_text() == "finished: true\n"


def test_typos_and_missing_keys_of_other_entry_points(tmp_path):
    line = _one_error_line(_run(tmp_path, "evaluate", "policy_checkpoint=p.pt", "+n_rolouts=1"))
    assert "'n_rolouts'" in line and "n_rollouts" in line
    line = _one_error_line(_run(tmp_path, "train_policy", "policy=bc_gmm_tiny", f"run_dir={tmp_path / 'r'}"))
    assert "missing" in line and "data.episodes" in line
    assert not (tmp_path / "r" / "config.yaml").exists()


@pytest.mark.parametrize(
    ("name", "overrides", "key"),
    [
        ("shard", ("input=in",), "output"),
        ("generate", (), "out"),
        ("evaluate", ("policy_checkpoint=p.pt",), "run_dir"),
        ("pretrain", SMOKE, "run_dir"),
        ("train_policy", ("policy=bc_gmm_tiny", "data.episodes=demos"), "run_dir"),
    ],
)
def test_an_output_that_cannot_be_a_folder_fails_before_any_work(tmp_path, name, overrides, key):
    existing = tmp_path / "a_file"
    existing.write_text("keep me")
    for target in (existing, existing / "sub"):
        line = _one_error_line(_run(tmp_path, name, *overrides, f"{key}={target}"))
        assert str(existing) in line, line
    assert existing.read_text() == "keep me"


def test_check_writable_names_the_folder_without_permission(tmp_path):
    if os.geteuid() == 0:
        pytest.skip("root may write anywhere")
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    with pytest.raises(ConfigError, match="not writable"):
        check_writable(locked / "run", "run_dir")


def test_a_run_folder_with_another_config_is_refused_with_the_differing_keys(tmp_path):
    import yaml

    old = {"trainer": {"lr": 0.1, "max_steps": 10}, "encoder": {"name": "vit_tiny"}}
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(old))
    longer = {"trainer": {"lr": 0.1, "max_steps": 20}, "encoder": {"name": "vit_tiny"}}
    check_run_folder(tmp_path, longer)  # a longer schedule continues the run
    other = {"trainer": {"lr": 0.2, "max_steps": 10}, "encoder": {"name": "resnet_tiny"}}
    with pytest.raises(ConfigError) as info:
        check_run_folder(tmp_path, other)
    msg = str(info.value)
    assert "trainer.lr: 0.1 -> 0.2" in msg and "encoder.name: 'vit_tiny' -> 'resnet_tiny'" in msg and "\n" not in msg
    check_run_folder(tmp_path, other, resume=False)
    assert config_changes(old, old) == []


def test_one_line_of_an_omegaconf_error_names_the_key():
    from omegaconf import OmegaConf
    from omegaconf.errors import MissingMandatoryValue

    cfg = OmegaConf.create({"data": {"episodes": "???"}})
    with pytest.raises(MissingMandatoryValue) as info:
        _ = cfg.data.episodes
    line = one_line(info.value)
    assert "data.episodes" in line and "\n" not in line


def test_named_entry_tables_take_new_entries_but_other_added_keys_must_exist():
    from hydra import compose, initialize_config_dir

    from r900ssl.cli import CONFIG_DIR, check_overrides
    from r900ssl.errors import ConfigError

    ok = ["+study=micro", "+encoders.mine={objective:moco_v3,arch:vit_tiny,steps:3}"]
    bad = ["+study=micro", "+frames.episode=3"]
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None):
        check_overrides(compose(config_name="study", overrides=ok), "study", ok)
        with pytest.raises(ConfigError, match="unknown key 'frames.episode'.*close matches: frames.episodes"):
            check_overrides(compose(config_name="study", overrides=bad), "study", bad)
        # a head's constructor keyword arguments are free-form (the quickstart's collection sets one)
        kw = ["+stage=s1", "+policy.kwargs.eval_sampling=mode"]
        check_overrides(compose(config_name="collect", overrides=kw), "collect", kw)


def test_generate_refuses_a_folder_made_with_other_settings_in_one_line(tmp_path):
    out = tmp_path / "demos"
    first = _run(tmp_path, "generate", f"out={out}", "episodes=0", "image_size=48", "progress=false")
    assert first.returncode == 0, first.stderr[-3000:]
    before = _folder_bytes(out)
    line = _one_error_line(_run(tmp_path, "generate", f"out={out}", "episodes=0", "image_size=64"))
    assert "other settings (image_size: 48 -> 64)" in line, line
    assert _folder_bytes(out) == before
    # each run's .hydra/ record is under its own hydra.run.dir, outside `out`; the refused one has none
    assert len(list((tmp_path / "outputs" / "hydra" / "generate").glob("*/.hydra/config.yaml"))) == 1


TINY_PRETRAIN = (*SMOKE, "frames.synthetic_frames=32", "trainer.max_steps=1", "logger.wandb.mode=disabled",
                 "trainer.progress=false")  # fmt: skip


def _folder_bytes(folder):
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_a_refused_rerun_changes_no_file_of_the_finished_run(tmp_path):
    run_dir = tmp_path / "run"
    first = _run(tmp_path, "pretrain", *TINY_PRETRAIN, "seed=3", f"hydra.run.dir={run_dir}")
    assert first.returncode == 0, first.stderr[-3000:]
    before = _folder_bytes(run_dir)
    assert {".hydra/config.yaml", ".hydra/overrides.yaml", ".hydra/hydra.yaml", "config.yaml"} <= set(before)
    line = _one_error_line(_run(tmp_path, "pretrain", *TINY_PRETRAIN, "seed=4", f"hydra.run.dir={run_dir}"))
    assert "holds a run with another config" in line and "seed: 3 -> 4" in line, line
    line = _one_error_line(_run(tmp_path, "pretrain", *TINY_PRETRAIN, "trainer.lr=abc", f"hydra.run.dir={run_dir}"))
    assert "trainer.lr" in line
    assert _folder_bytes(run_dir) == before  # .hydra/* included, and no file added


def test_the_hydra_record_is_what_hydra_writes(tmp_path):
    from omegaconf import OmegaConf

    ours, hydras = tmp_path / "ours", tmp_path / "hydras"
    for folder, extra in ((ours, ()), (hydras, ("hydra.output_subdir=.hydra",))):
        proc = _run(tmp_path, "pretrain", *TINY_PRETRAIN, f"hydra.run.dir={folder}", *extra)
        assert proc.returncode == 0, proc.stderr[-3000:]
    for name in ("config.yaml", "overrides.yaml"):
        assert (ours / ".hydra" / name).read_bytes() == (hydras / ".hydra" / name).read_bytes(), name
    a = OmegaConf.to_container(OmegaConf.load(ours / ".hydra" / "hydra.yaml"))["hydra"]
    b = OmegaConf.to_container(OmegaConf.load(hydras / ".hydra" / "hydra.yaml"))["hydra"]
    assert (a.pop("output_subdir"), b.pop("output_subdir")) == (None, ".hydra")
    for node in (a, b):  # where each run went, and how it was told to
        node.pop("run"), node.pop("runtime")
        node["overrides"]["hydra"] = [o for o in node["overrides"]["hydra"]
                                      if not o.startswith(("hydra.run.dir", "hydra.output_subdir"))]  # fmt: skip
    assert a == b


@pytest.mark.parametrize(
    ("override", "words"),
    [
        ("+experiment=nosuch_cell", ("unknown experiment 'nosuch_cell'; choices: ", "moco_vits", "dino_r18")),
        ("objective=byol", ("unknown objective 'byol'; choices: dino, mae, moco_v3",)),
    ],
)
def test_an_unknown_group_choice_is_one_line_that_lists_the_choices(tmp_path, override, words):
    line = _one_error_line(_run(tmp_path, "pretrain", override, "trainer=cpu_smoke", f"run_dir={tmp_path / 'run'}"))
    assert all(w in line for w in words), line
    assert not (tmp_path / "run").exists()


def test_a_bad_override_of_a_multirun_is_one_line_too(tmp_path):
    line = _one_error_line(_run(tmp_path, "pretrain", "-m", "+experiment=moco_vits,nosuch_cell", "trainer=cpu_smoke",
                                "trainer.lr=abc"))  # fmt: skip
    assert "trainer.lr" in line and "'abc'" in line, line


def test_the_entry_points_use_hydra_through_its_public_api_only():
    """Nothing in the package names Hydra's ``_internal`` modules, and the command-line plumbing ends no
    process with ``os._exit``: one Hydra minor release must not be able to break every entry point."""
    import r900ssl

    package = Path(r900ssl.__file__).parent
    assert [str(p.relative_to(package)) for p in sorted(package.rglob("*.py")) if "_internal" in p.read_text()] == []
    assert "os._exit" not in (package / "cli.py").read_text()


def test_a_simulator_command_prints_no_library_chatter(tmp_path):
    proc = _run(tmp_path, "generate", "episodes=1", "workers=1", "progress=false", f"out={tmp_path / 'demos'}")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "OpenGL_accelerate" not in proc.stdout + proc.stderr
    assert proc.stdout.strip().startswith("{") and not proc.stderr.strip(), proc.stdout + proc.stderr
