import pytest
from hydra.errors import ConfigCompositionException, MissingConfigException

from r900ssl.engine.trainer import TrainerConfig
from r900ssl.errors import ConfigError
from r900ssl.pretrain import effective_config, run

FRAMES = {"vitb": 1_280_000, "vits": 700_000, "r50": 700_000, "r18": 300_000}  # R900 Sec. IV-C
ENCODER = {"vitb": "vit_base", "vits": "vit_small", "r50": "resnet50", "r18": "resnet18"}
OBJECTIVE = {"mae": "mae", "moco": "moco_v3", "dino": "dino"}
# The original papers' recipes: (optimizer, global batch, epochs)
RECIPE = {
    ("moco", "vit"): ("adamw", 4096, 300),
    ("moco", "r"): ("lars", 4096, 100),
    ("dino", "vit"): ("adamw", 1024, 100),
    ("dino", "r"): ("sgd", 1024, 100),
    ("mae", "vit"): ("adamw", 4096, 800),
    ("mae", "r"): ("adamw", 4096, 800),
}
CELLS = [f"{o}_{a}" for o in OBJECTIVE for a in FRAMES]


@pytest.mark.parametrize("cell", CELLS)
def test_each_cell_has_the_paper_data_size_lr_and_original_recipe(compose_pretrain, tmp_path, cell):
    cfg = effective_config(compose_pretrain(f"+experiment={cell}", f"run_dir={tmp_path}"))
    obj, arch = cell.split("_")
    optimizer, batch, epochs = RECIPE[(obj, "vit" if arch.startswith("vit") else "r")]
    assert cfg.name == cell and cfg.encoder.name == ENCODER[arch] and cfg.objective.name == OBJECTIVE[obj]
    assert cfg.frames.num_frames == FRAMES[arch]
    assert cfg.trainer.lr == 1e-5
    assert (cfg.trainer.optimizer, cfg.trainer.batch_size, cfg.recipe.epochs) == (optimizer, batch, epochs)
    assert cfg.trainer.max_steps == epochs * (FRAMES[arch] // batch)
    assert cfg.trainer.precision == "bf16" and cfg.export == f"{tmp_path}/encoder.pt"
    if obj == "mae":
        assert tuple(cfg.trainer.betas) == (0.9, 0.95) and cfg.trainer.weight_decay == 0.05
    if obj == "dino":
        assert cfg.trainer.grad_clip == 3.0 and cfg.objective.freeze_last_layer_steps == FRAMES[arch] // 1024
        if arch.startswith("vit"):
            assert (cfg.trainer.weight_decay, cfg.trainer.weight_decay_end) == (0.04, 0.4)


def test_which_vit_small_each_cell_builds(compose_pretrain, tmp_path):
    heads = {
        c: effective_config(compose_pretrain(f"+experiment={c}", f"run_dir={tmp_path}")).encoder.num_heads
        for c in ("moco_vits", "dino_vits", "mae_vits")
    }
    assert heads == {"moco_vits": 12, "dino_vits": 6, "mae_vits": 6}


def test_cpu_smoke_swaps_in_tiny_parts_and_command_line_wins(compose_pretrain, tmp_path):
    cfg = effective_config(
        compose_pretrain("+experiment=dino_vitb", "trainer=cpu_smoke", f"run_dir={tmp_path}")
    )
    assert cfg.encoder.name == "vit_tiny" and cfg.encoder.image_size == 64
    assert cfg.objective.out_dim == 64  # r900ssl/configs/smoke/objective/dino.yaml
    assert cfg.views.local_size == 32 and cfg.views.n_local == 2  # DINO's smoke crops, same file
    assert cfg.frames.synthetic and cfg.trainer.max_steps == 40 and cfg.trainer.precision == "fp32"
    assert cfg.trainer.optimizer == "adamw" and cfg.trainer.weight_decay_end == 0.4  # the cell's optimiser
    r18 = effective_config(
        compose_pretrain(
            "+experiment=moco_r18", "trainer=cpu_smoke", "trainer.max_steps=7", f"run_dir={tmp_path}"
        )
    )
    assert (
        r18.encoder.name == "resnet_tiny" and r18.trainer.optimizer == "lars" and r18.trainer.max_steps == 7
    )
    # an encoder chosen on the command line is kept (the study passes encoder=vit_tiny)
    chosen = effective_config(
        compose_pretrain(
            "+experiment=moco_vits", "trainer=cpu_smoke", "encoder=resnet_tiny", f"run_dir={tmp_path}"
        )
    )
    assert chosen.encoder.name == "resnet_tiny"


@pytest.mark.parametrize(
    "override,listed",
    [
        ("+experiment=moco_vitz", "moco_vits"),
        ("encoder=vit_smal", "vit_small"),
        ("trainer=gpu_smoke", "cpu_smoke"),
    ],
)
def test_unknown_config_names_list_the_choices(compose_pretrain, override, listed):
    with pytest.raises(MissingConfigException) as info:
        compose_pretrain(override)
    assert "Available options" in str(info.value) and listed in str(info.value)


def test_unknown_optimizer_and_missing_frames_are_one_line_errors(compose_pretrain, tmp_path):
    with pytest.raises(ConfigError, match="unknown optimizer 'lamb'"):
        run(compose_pretrain("+experiment=moco_vits", "trainer.optimizer=lamb", f"run_dir={tmp_path}"))
    with pytest.raises(ConfigError, match="set frames.shards=.* or frames.synthetic=true"):
        run(
            compose_pretrain(
                "+experiment=moco_r18", "trainer=cpu_smoke", "frames.synthetic=false", f"run_dir={tmp_path}"
            )
        )


def test_slurm_launcher_config_composes(tmp_path):
    from hydra import compose, initialize_config_dir

    from r900ssl.cli import CONFIG_DIR

    with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None):
        cfg = compose("pretrain", overrides=["+experiment=moco_vits", "hydra/launcher=slurm", f"run_dir={tmp_path}"],
                      return_hydra_config=True)  # fmt: skip
    launcher = cfg.hydra.launcher
    assert launcher._target_.endswith("SlurmLauncher")
    assert launcher.gpus_per_node == 8 and launcher.tasks_per_node == 8  # one DDP process per GPU
    assert launcher.additional_parameters.requeue is True and launcher.max_num_timeout > 0


def test_command_line_values_win_over_the_smoke_swap(compose_pretrain_as_run, tmp_path):
    cfg = compose_pretrain_as_run(
        "+experiment=dino_vits", "trainer=cpu_smoke", "objective.out_dim=128", "encoder.image_size=32",
        "views.local_size=16", "trainer.max_steps=3", f"run_dir={tmp_path}",
    )  # fmt: skip
    assert cfg["encoder"] == {"name": "vit_tiny", "image_size": 32, "pretrained": None}
    assert cfg["objective"]["out_dim"] == 128 and cfg["objective"]["hidden_dim"] == 64  # the rest of the smoke head
    assert cfg["views"]["local_size"] == 16 and cfg["views"]["n_local"] == 2
    assert cfg["trainer"]["max_steps"] == 3 and cfg["trainer"]["lr"] == 1e-3


def test_python_compose_and_the_cli_train_with_the_same_config(compose_pretrain, compose_pretrain_as_run, tmp_path):
    # compose() in Python gives what the entry point runs: no command-line-only merge is left to apply
    overrides = ("+experiment=moco_r18", "trainer=cpu_smoke", "objective.out_dim=128", f"run_dir={tmp_path}")
    from omegaconf import OmegaConf

    assert OmegaConf.to_container(effective_config(compose_pretrain(*overrides))) == {
        k: v for k, v in compose_pretrain_as_run(*overrides).items()
    }


def test_the_study_pretrain_overrides_compose(compose_pretrain_as_run, tmp_path):
    """r900ssl.study.steps.pretrain passes encoder=<arch>; the cell's ViT settings apply to that encoder."""
    quick = compose_pretrain_as_run(
        "+experiment=moco_vits", "trainer=cpu_smoke", "encoder=vit_tiny", "frames.shards=[a.tar,b.tar]",
        "frames.synthetic=false", f"run_dir={tmp_path}", "seed=3", "device=cpu", "frames.num_frames=640",
        "trainer.max_steps=10",
    )  # fmt: skip
    assert quick["encoder"]["name"] == "vit_tiny" and quick["encoder"]["num_heads"] == 12
    assert quick["frames"]["shards"] == ["a.tar", "b.tar"] and quick["trainer"]["max_steps"] == 10
    paper = compose_pretrain_as_run("+experiment=dino_vits", "trainer=default", "encoder=vit_small",
                                    "frames.num_frames=700000", f"run_dir={tmp_path}")  # fmt: skip
    assert (paper["encoder"]["num_heads"], paper["encoder"]["drop_path_rate"]) == (6, 0.1)
    assert paper["trainer"]["max_steps"] == 68300 and paper["objective"]["freeze_last_layer_steps"] == 683


def test_steps_follow_the_frame_count_and_recipe_epochs(compose_pretrain_as_run, tmp_path):
    cfg = compose_pretrain_as_run("+experiment=dino_r18", "frames.num_frames=20480", f"run_dir={tmp_path}")
    assert (cfg["trainer"]["max_steps"], cfg["trainer"]["warmup_steps"]) == (100 * 20, 10 * 20)
    assert cfg["objective"]["freeze_last_layer_steps"] == 20
    few = compose_pretrain_as_run("+experiment=dino_r18", "frames.num_frames=100", f"run_dir={tmp_path}")
    assert few["trainer"]["max_steps"] == 0  # fewer frames than one batch: TrainerConfig refuses 0 steps
    with pytest.raises(ConfigError, match="max_steps must be >= 1"):
        TrainerConfig.from_dict(few["trainer"])


def test_a_misspelt_trainer_key_fails_at_compose_time(compose_pretrain, tmp_path):
    for trainer in ("default", "cpu_smoke"):
        with pytest.raises(ConfigCompositionException, match="lr_max"):
            compose_pretrain("+experiment=moco_vits", f"trainer={trainer}", "trainer.lr_max=1")
        with pytest.raises(ConfigCompositionException, match="momentun"):
            compose_pretrain("+experiment=moco_vits", f"trainer={trainer}", "trainer.momentun=0.5")
    # a key added on purpose (+) composes; the trainer then refuses it with the list of valid ones
    with pytest.raises(ConfigError, match=r"unknown trainer option\(s\) lr_max; choices: .*max_steps"):
        run(compose_pretrain("+experiment=moco_vits", "+trainer.lr_max=1", f"run_dir={tmp_path}"))
