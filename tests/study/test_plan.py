import pytest
from hydra import compose, initialize_config_dir

from r900ssl.cli import CONFIG_DIR
from r900ssl.errors import ConfigError
from r900ssl.study.plan import build_plan
from r900ssl.study.run import run_study, study_names


def _cfg(study: str, *overrides: str):
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None):
        return compose(config_name="study", overrides=[f"+study={study}", "device=cpu", *overrides])


def test_every_study_composes_and_names_the_steps_its_tables_need(tmp_path):
    assert {"quickstart", "micro", "paper_table4", "paper_table5", "paper_table7"} <= set(study_names())
    steps = {
        s: list(build_plan(_cfg(s, f"run_dir={tmp_path / s}"), echo=False).graph.order())
        for s in study_names()
    }
    assert steps["quickstart"][0] == "frames" and steps["quickstart"][-1] == "report"
    assert {"pretrain_mae_vit_small", "pretrain_moco_vit_small", "pretrain_dino_vit_small"} <= set(
        steps["paper_table4"]
    )
    assert {f"eval_moco_{a}_bc_gmm" for a in ("resnet18", "resnet50", "vit_small", "vit_base")} <= set(
        steps["paper_table5"]
    )
    assert {"eval_bc_end_to_end", "eval_diffusion_policy", "eval_moco_vit_small_bc_gmm"} <= set(
        steps["paper_table7"]
    )
    assert "saliency_bc_end_to_end" not in steps["paper_table7"]  # end-to-end encoders get no saliency step
    assert steps["cpu_paradigm1"] == ["collect", "report"]  # Paradigm I alone: no frames, no pre-training


def test_the_paradigm_i_study_narrows_nothing(tmp_path):
    from r900ssl.collect.gain import NARROWING

    cfg = _cfg("cpu_paradigm1", f"run_dir={tmp_path}")
    collect = cfg.collect
    settings = [*collect.overrides, *[o for s in collect.stages for o in s.overrides]]
    assert not [o for o in settings if o.split("=")[0].removeprefix("sim.") in NARROWING]
    assert [s.stage for s in collect.stages] == ["s1", "s2"]


def test_imagenet_columns_run_only_with_local_weights(tmp_path):
    plan = build_plan(_cfg("paper_table4", f"run_dir={tmp_path}"), echo=False)
    assert not any(s.startswith("import_") for s in plan.graph.steps)
    assert (
        "moco_vit_small_imagenet: ImageNet weights not given (set imagenet_weights.moco_v3=/path/to/checkpoint)"
        in plan.not_run
    )
    weights = tmp_path / "mocov3.pth"
    plan = build_plan(
        _cfg("paper_table4", f"run_dir={tmp_path}", f"imagenet_weights.moco_v3={weights}"), echo=False
    )
    assert "import_moco_vit_small_imagenet" in plan.graph.steps
    assert "import_moco_vit_small_imagenet" in plan.graph.steps["policy_moco_vit_small_imagenet_bc_gmm"].deps
    assert not any(r.startswith("moco_vit_small_imagenet") for r in plan.not_run)


def test_changing_rollouts_reruns_only_evaluation_and_report(tmp_path):
    a = build_plan(_cfg("quickstart", f"run_dir={tmp_path}"), echo=False).graph.fingerprints()
    b = build_plan(
        _cfg("quickstart", f"run_dir={tmp_path}", "eval.rollouts=7"), echo=False
    ).graph.fingerprints()
    changed = {k for k in a if a[k] != b[k]}
    assert changed == {"eval_moco_vit_tiny_bc_gmm", "eval_untrained_vit_tiny_spatial_bc_gmm", "report"}
    c = build_plan(_cfg("quickstart", f"run_dir={tmp_path}", "encoders.moco_vit_tiny.steps=301"), echo=False)
    changed = {k for k, v in c.graph.fingerprints().items() if a[k] != v}
    assert changed == {"pretrain_moco_vit_tiny", "policy_moco_vit_tiny_bc_gmm", "eval_moco_vit_tiny_bc_gmm",
                       "saliency_moco_vit_tiny_bc_gmm", "report"}  # fmt: skip


def test_bad_study_configs_fail_with_one_line(tmp_path):
    with pytest.raises(ConfigError, match=r"unknown policy head of 'p': 'gmm'; choices: bc_gmm, diffusion"):
        build_plan(_cfg("micro", f"run_dir={tmp_path}", "+policies.p.policy=gmm"), echo=False)
    with pytest.raises(
        ConfigError, match=r"unknown encoder of policy 'p': 'nope'; choices: end_to_end, moco_vit_tiny"
    ):
        build_plan(
            _cfg("micro", f"run_dir={tmp_path}", "+policies.p.policy=bc_gmm", "+policies.p.encoder=nope"),
            echo=False,
        )
    with pytest.raises(
        ConfigError, match=r"unknown target_task 'stack'; choices: stack_extended, stack_two_layer"
    ):
        build_plan(_cfg("micro", f"run_dir={tmp_path}", "target_task=stack"), echo=False)
    with (
        pytest.raises(ConfigError, match="choose a study with \\+study=<name>; choices: cpu_attention, cpu_dart, cpu_paradigm1, cpu_seeds, cpu_table4, cpu_table7, micro, paper_table4"),
        initialize_config_dir(config_dir=CONFIG_DIR, version_base=None),
    ):
        run_study(compose(config_name="study"))


def test_dry_run_lists_steps_without_running_them(tmp_path, capsys):
    run_study(_cfg("micro", f"run_dir={tmp_path}", "dry_run=true"))
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert lines[0].startswith("study micro: ") and "to run, 0 done" in lines[0]
    assert lines[1] == f"run_dir: {tmp_path}"
    assert "pretrain_moco_vit_tiny" in out and "todo" in out
    # A step that needs nothing earlier shows its command, with the paths the real run writes to.
    frames = lines.index(next(line for line in lines if line.startswith("frames ")))
    assert lines[frames + 1].startswith("    $ python -m r900ssl.generate task=push actor=pusher ")
    assert f"out={tmp_path / 'steps' / 'frames' / 'shards'}" in lines[frames + 1]
    assert "(reads what frames wrote: its command is known once they have run)" in out
    assert "(runs in the study's own process" in out
    assert not (tmp_path / "steps").exists()


def test_objectives_and_heads_come_from_the_registries(tmp_path):
    from r900ssl.objectives import OBJECTIVES
    from r900ssl.objectives import load_all as load_objectives
    from r900ssl.policies import POLICIES
    from r900ssl.policies import load_all as load_policies
    from r900ssl.study.plan import objective_names, policy_heads

    assert objective_names() == load_objectives().names() and "moco_v3" in objective_names()
    assert policy_heads() == load_policies().names()
    with pytest.raises(ConfigError, match=r"unknown objective of encoder 'moco_vit_tiny': 'moco'; choices: .*moco_v3"):
        build_plan(_cfg("micro", f"run_dir={tmp_path}", "encoders.moco_vit_tiny.objective=moco"), echo=False)
    # An objective and a head registered the documented way are accepted without touching the study.
    OBJECTIVES.register("toy_objective")(lambda encoder: None)
    POLICIES.register("toy_head")(lambda **kw: None)
    try:
        overrides = [
            "encoders.moco_vit_tiny.objective=toy_objective",
            "+policies.toy={policy: toy_head, encoder: moco_vit_tiny}",
        ]
        plan = build_plan(_cfg("micro", f"run_dir={tmp_path}", *overrides), echo=False)
    finally:
        OBJECTIVES._entries.pop("toy_objective")
        POLICIES._entries.pop("toy_head")
    assert {"pretrain_moco_vit_tiny", "policy_toy", "eval_toy"} <= set(plan.graph.steps)
    assert plan.graph.steps["policy_toy"].config["policy"] == "toy_head"


UNTRAINED = (
    "+encoders.untrained_vit_tiny={arch: vit_tiny, data: untrained}",
    # bc_gmm_e2e trains its encoder by default: the untrained encoder is frozen all the same.
    "+policies.untrained_vit_tiny_bc_gmm={policy: bc_gmm, config: bc_gmm_e2e, encoder: untrained_vit_tiny, steps: 5}",
)


def test_untrained_encoder_has_no_step_of_its_own_and_its_policy_follows_the_demos(tmp_path):
    only_untrained = ("~encoders.moco_vit_tiny", "~policies.moco_vit_tiny_bc_gmm", *UNTRAINED)
    plan = build_plan(_cfg("micro", f"run_dir={tmp_path}", *only_untrained), echo=False)
    graph = plan.graph
    # Nothing to pre-train, so no frames either.
    assert graph.order() == ["demos", "policy_untrained_vit_tiny_bc_gmm", "eval_untrained_vit_tiny_bc_gmm",
                             "saliency_untrained_vit_tiny_bc_gmm", "report"]  # fmt: skip
    step = graph.steps["policy_untrained_vit_tiny_bc_gmm"]
    assert step.deps == ("demos",)
    assert step.config["untrained"] == {"kwargs": {}}
    assert (step.config["arch"], step.config["config"], step.config["seed"]) == ("vit_tiny", "bc_gmm_e2e", 0)
    row = graph.steps["report"].config["policies"]["untrained_vit_tiny_bc_gmm"]
    assert (row["data"], row["objective"], row["encoder_step"], row["end_to_end"]) == ("untrained", None, None, False)
    # The weights come from the study's seed: another seed is another encoder, so the policy is redone.
    other = build_plan(_cfg("micro", f"run_dir={tmp_path}", "seed=1", *only_untrained), echo=False).graph
    assert other.fingerprints()[step.name] != graph.fingerprints()[step.name]


def test_adding_a_random_init_row_leaves_every_other_step_as_it_was(tmp_path):
    before = build_plan(_cfg("micro", f"run_dir={tmp_path}"), echo=False).graph.fingerprints()
    after = build_plan(_cfg("micro", f"run_dir={tmp_path}", *UNTRAINED), echo=False).graph.fingerprints()
    assert {k for k in after if before.get(k) != after[k]} == {
        "policy_untrained_vit_tiny_bc_gmm", "eval_untrained_vit_tiny_bc_gmm", "saliency_untrained_vit_tiny_bc_gmm",
        "report",
    }  # fmt: skip


def test_bad_untrained_encoders_fail_with_one_line(tmp_path):
    with pytest.raises(ConfigError, match=r"^unknown data of encoder 'u': 'untrainde'; choices: imagenet, random, untrained$"):
        build_plan(_cfg("micro", f"run_dir={tmp_path}", "+encoders.u={arch: vit_tiny, data: untrainde}"), echo=False)
    with pytest.raises(ConfigError, match=r"^encoder 'u' is untrained \(random init\) and takes no objective; found objective: moco_v3"):
        build_plan(_cfg("micro", f"run_dir={tmp_path}", "+encoders.u={arch: vit_tiny, data: untrained, objective: moco_v3}"),
                   echo=False)  # fmt: skip
    with pytest.raises(ConfigError, match=r"^encoder 'u' needs 'arch'"):
        build_plan(_cfg("micro", f"run_dir={tmp_path}", "+encoders.u={data: untrained}"), echo=False)


def test_dry_run_lists_the_random_init_policy(tmp_path, capsys):
    run_study(_cfg("micro", f"run_dir={tmp_path}", "dry_run=true", *UNTRAINED))
    lines = capsys.readouterr().out.splitlines()
    assert any(line.split()[:2] == ["policy_untrained_vit_tiny_bc_gmm", "todo"] for line in lines)
    assert not any(line.startswith(("pretrain_untrained", "import_untrained")) for line in lines)


def test_training_seeds_train_and_evaluate_every_row_once_per_seed_on_the_same_starts(tmp_path):
    one = build_plan(_cfg("micro", f"run_dir={tmp_path}", *UNTRAINED), echo=False).graph
    seeded = build_plan(_cfg("micro", f"run_dir={tmp_path}", *UNTRAINED, "training_seeds=[0,3]"), echo=False).graph
    for row in ("moco_vit_tiny_bc_gmm", "untrained_vit_tiny_bc_gmm"):
        assert f"policy_{row}" in one.steps and f"policy_{row}" not in seeded.steps
        trainings = [seeded.steps[f"policy_{row}_seed{s}"] for s in (0, 3)]
        assert [t.config["seed"] for t in trainings] == [0, 3]
        # Seed 0 trains what the one-run study trains; only the seed differs between the two trainings.
        assert trainings[0].config == one.steps[f"policy_{row}"].config
        assert {k for k in trainings[0].config if trainings[0].config[k] != trainings[1].config[k]} == {"seed"}
        evals = [seeded.steps[f"eval_{row}_seed{s}"] for s in (0, 3)]
        assert evals[0].config == evals[1].config == one.steps[f"eval_{row}"].config  # the same rollout starts
        assert [e.deps[0] for e in evals] == [f"policy_{row}_seed0", f"policy_{row}_seed3"]
        assert seeded.steps[f"saliency_{row}"].deps[0] == f"policy_{row}_seed0"
        runs = seeded.steps["report"].config["policies"][row]["runs"]
        assert runs == [{"seed": s, "policy_step": f"policy_{row}_seed{s}", "eval_step": f"eval_{row}_seed{s}"}
                        for s in (0, 3)]  # fmt: skip
    assert one.steps["report"].config["policies"]["moco_vit_tiny_bc_gmm"]["runs"] == [
        {"seed": None, "policy_step": "policy_moco_vit_tiny_bc_gmm", "eval_step": "eval_moco_vit_tiny_bc_gmm"}
    ]
    # Steps that do not train a policy are the same steps either way.
    assert {k: v for k, v in one.fingerprints().items() if k in ("frames", "demos", "pretrain_moco_vit_tiny")} == {
        k: v for k, v in seeded.fingerprints().items() if k in ("frames", "demos", "pretrain_moco_vit_tiny")
    }


@pytest.mark.parametrize(("value", "message"), [
    ("[]", r"^training_seeds=\[\], expected null or a non-empty list of integers, e\.g\. \[0,1,2\]$"),
    ("[0,0]", r"^training_seeds=\[0, 0\] repeats a seed$"),
    ("[0,x]", r"^training_seeds=\[0, 'x'\]: 'x' is not a non-negative integer$"),
    ("3", r"^training_seeds=3, expected null or a non-empty list"),
])  # fmt: skip
def test_bad_training_seeds_fail_with_one_line(tmp_path, value, message):
    with pytest.raises(ConfigError, match=message):
        build_plan(_cfg("micro", f"run_dir={tmp_path}", f"training_seeds={value}"), echo=False)


def test_the_seeds_study_is_cpu_table4s_spatial_rows_four_times(tmp_path):
    table4 = build_plan(_cfg("cpu_table4", f"run_dir={tmp_path}"), echo=False).graph
    seeds = build_plan(_cfg("cpu_seeds", f"run_dir={tmp_path}"), echo=False).graph
    prints4, prints = table4.fingerprints(), seeds.fingerprints()
    for step in ("frames", "pretrain_moco_vit_tiny", "demos"):  # the same frames, encoder and demonstrations
        assert prints[step] == prints4[step]
    for row in ("moco_vit_tiny_spatial_bc_gmm", "untrained_vit_tiny_spatial_bc_gmm"):
        trainings = [seeds.steps[f"policy_{row}_seed{s}"].config for s in range(4)]
        assert trainings[0] == table4.steps[f"policy_{row}"].config  # seed 0 is cpu_table4's own training
        assert [t["seed"] for t in trainings] == [0, 1, 2, 3]
        assert seeds.steps[f"eval_{row}_seed3"].config == table4.steps[f"eval_{row}"].config
    assert not any(s.startswith(("policy_dino", "policy_mae", "policy_bc_end")) for s in seeds.steps)


def test_the_dart_study_is_cpu_seeds_with_disturbed_demonstrations(tmp_path):
    seeds = build_plan(_cfg("cpu_seeds", f"run_dir={tmp_path}"), echo=False).graph
    dart = build_plan(_cfg("cpu_dart", f"run_dir={tmp_path}"), echo=False).graph
    assert sorted(dart.steps) == sorted(seeds.steps)
    prints, prints_seeds = dart.fingerprints(), seeds.fingerprints()
    for step in ("frames", "pretrain_moco_vit_tiny"):
        assert prints[step] == prints_seeds[step]
    overrides = dart.steps["demos"].config["demos"]["overrides"]
    assert overrides == [*seeds.steps["demos"].config["demos"]["overrides"], "expert.execution_noise=0.002"]
    assert prints["demos"] != prints_seeds["demos"]  # and so every training after it


def test_the_attention_study_adds_three_rows_to_cpu_seeds_and_keeps_its_steps(tmp_path):
    seeds = build_plan(_cfg("cpu_seeds", f"run_dir={tmp_path}"), echo=False).graph
    att = build_plan(_cfg("cpu_attention", f"run_dir={tmp_path}"), echo=False).graph
    prints, prints_seeds = att.fingerprints(), seeds.fingerprints()
    for step, value in prints_seeds.items():  # cpu_seeds' frames, encoder, demos and spatial rows are reused
        if step != "report":
            assert prints[step] == value, step
    added = sorted(set(att.steps) - set(seeds.steps) - {"report"})
    rows = ["moco_vit_tiny", "untrained_vit_tiny", "untrained_sincos_vit_tiny"]
    assert added == sorted(f"{kind}_{row}_attention_bc_gmm_seed{s}" for row in rows for s in range(4)
                           for kind in ("policy", "eval"))  # fmt: skip
    control = att.steps["policy_untrained_sincos_vit_tiny_attention_bc_gmm_seed0"].config
    assert control["untrained"] == {"kwargs": {"pos_embed": "sincos"}}
    assert "policy.readout=attention" in control["overrides"]
