"""Dataset generators: episode files in the foundation format, seeded, resumable, worker-independent."""

import json
import subprocess
import sys

import numpy as np
import pytest
from omegaconf import OmegaConf

from r900ssl.cli import CONFIG_DIR
from r900ssl.data.episodes import EpisodeReader
from r900ssl.errors import ConfigError
from r900ssl.sim.generate import generate


def config(out, **over):
    cfg = OmegaConf.load(f"{CONFIG_DIR}/generate.yaml")
    task = over.pop("task", "stack_two_layer")
    cfg.task = OmegaConf.load(f"{CONFIG_DIR}/task/{task}.yaml")
    del cfg["defaults"], cfg["hydra"]
    cfg.out = str(out)
    cfg.progress = False
    for k, v in over.items():
        OmegaConf.update(cfg, k, v)
    return OmegaConf.to_container(cfg, resolve=True)


@pytest.mark.slow
def test_generate_expert_episodes_resume_and_do_not_depend_on_workers(tmp_path):
    cfg = config(tmp_path / "a", episodes=3, chunk=1, image_size=48, stage_label="demo")
    first = generate(cfg)
    assert first["chunks_made"] == 3 and first["success_sim_made"] == 3
    r = EpisodeReader(tmp_path / "a")
    assert r.names() == ["ep_000000", "ep_000001", "ep_000002"]
    attrs = r.attrs("ep_000001")
    assert attrs["task"] == "stack_two_layer" and attrs["subtask"] == "full" and attrs["stage"] == "demo"
    assert attrs["seed"] == 1 and attrs["success_sim"] is True and isinstance(attrs["success"], bool)
    assert attrs["meta"]["sim"]["success"] is True and len(attrs["green_start"]) == 3
    ep = r["ep_000001"]
    assert ep.top_rgb.shape[1:] == (48, 48, 3) and ep.bottom_rgb.shape == ep.top_rgb.shape
    assert ep.actions.shape == ep.proprio.shape == (len(ep.top_rgb), 5)
    assert ep.flags.shape == (len(ep.top_rgb), 3)

    # A rerun makes nothing; a larger request makes only the missing chunk.
    assert generate(cfg)["chunks_made"] == 0
    more = generate({**cfg, "episodes": 4})
    assert more["chunks_made"] == 1 and more["chunks_skipped"] == 3

    # Episode k depends only on seed + k: two workers and another chunking give the same episode 2.
    other = generate(config(tmp_path / "b", episodes=4, chunk=2, workers=2, image_size=48))
    assert other["chunks_made"] == 2
    a = EpisodeReader(tmp_path / "a")["ep_000002"]
    b = EpisodeReader(tmp_path / "b")["ep_000002"]
    np.testing.assert_array_equal(a.actions, b.actions)
    np.testing.assert_array_equal(a.top_rgb, b.top_rgb)


def test_generate_random_grasp_episodes_carry_both_labels(tmp_path):
    out = generate(
        config(tmp_path, actor="random_grasp", episodes=4, chunk=4, image_size=48, stage_label="S1")
    )
    r = EpisodeReader(tmp_path)
    for name in r.names():
        a = r.attrs(name)
        assert a["subtask"] == "grasp" and a["stage"] == "S1"
        assert a["meta"]["actor"] == "random_grasp" and len(a["meta"]["actor_target"]) == 2
        assert {"success", "success_sim"} <= set(a)
    assert out["episodes_made"] == 4


def test_generate_push_video_into_frame_shards(tmp_path):
    cfg = config(tmp_path, task="push", actor="pusher", episodes=2, chunk=1, image_size=32, cameras=["top"])
    cfg["task"].update(steps_per_episode=12, frames_per_shard=5)
    out = generate(cfg)
    index = json.loads((tmp_path / "index.json").read_text())
    assert out["frames"] == index["total_frames"] == 24
    assert len(index["shards"]) == 6 and all((tmp_path / s["name"]).exists() for s in index["shards"])
    again = generate(cfg)
    assert again["chunks_made"] == 0 and again["frames"] == 24


def test_generate_rejects_bad_choices(tmp_path):
    with pytest.raises(ConfigError, match="actor 'pusher' does not fit task 'stack_two_layer'"):
        generate(config(tmp_path, actor="pusher"))
    with pytest.raises(ConfigError, match="episodes=-1"):
        generate(config(tmp_path, episodes=-1))


@pytest.mark.parametrize("module", ["r900ssl.generate", "r900ssl.sim.generate"])  # the entry point, its alias
def test_cli_prints_one_line_error(module):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            module,
            "actor=random_stack",
            "task=stack_extended",
            "episodes=1",
        ],
        check=False,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert (
        proc.stderr.strip()
        .splitlines()[-1]
        .startswith("error: actor 'random_stack' does not fit task 'stack_extended'")
    )


def test_a_folder_made_with_other_settings_is_refused(tmp_path):
    cfg = config(tmp_path, episodes=0, chunk=1, image_size=48)
    generate(cfg)
    recorded = json.loads((tmp_path / "settings.json").read_text())
    assert recorded["image_size"] == 48 and recorded["actor"] == "expert" and "out" not in recorded
    generate({**cfg, "workers": 2, "episodes": 0})  # how it runs may change
    for change, key in (({"image_size": 64}, "image_size"), ({"actor": "random_grasp"}, "actor")):
        with pytest.raises(ConfigError, match=rf"other settings \({key}: "):
            generate({**cfg, **change})
    other_task = config(tmp_path, task="stack_extended", episodes=0, chunk=1, image_size=48)
    with pytest.raises(ConfigError, match=r"other settings \(task\."):
        generate(other_task)
    assert json.loads((tmp_path / "settings.json").read_text()) == recorded


def test_a_folder_made_before_the_expert_grasp_and_disturbance_settings_resumes_with_their_old_values(tmp_path):
    cfg = config(tmp_path, episodes=0, chunk=1, image_size=48)
    generate(cfg)
    recorded = json.loads((tmp_path / "settings.json").read_text())
    assert (recorded["expert"]["grasp_yaw"], recorded["expert"]["hold_gap"]) == ("align", 0.018)
    for key in ("grasp_yaw", "hold_gap", "execution_noise", "execution_corr"):
        del recorded["expert"][key]
    (tmp_path / "settings.json").write_text(json.dumps(recorded))
    generate(cfg)  # made with the expert's settings of then: align, 0.018
    keep = {**cfg, "expert": {**cfg["expert"], "grasp_yaw": "keep"}}
    with pytest.raises(ConfigError, match=r"other settings \(expert.grasp_yaw: 'align' -> 'keep'"):
        generate(keep)
    disturbed = {**cfg, "expert": {**cfg["expert"], "execution_noise": 0.002}}
    with pytest.raises(ConfigError, match=r"other settings \(expert.execution_noise: 0.0 -> 0.002"):
        generate(disturbed)


def test_episodes_record_the_step_that_completed_the_task(tmp_path):
    from r900ssl.data.episodes import EpisodeReader
    from r900ssl.sim import make_env as build

    cfg = config(tmp_path, episodes=1, chunk=1, image_size=32, cameras=["top"])
    generate(cfg)
    reader = EpisodeReader(tmp_path)
    name = reader.names()[0]
    attrs, ep = reader.attrs(name), reader.load(name)
    step = attrs["success_step"]
    assert 0 < step < len(ep.actions) - 1  # the release and retreat follow it
    # replaying the recorded actions completes the task at exactly that step
    env = build("stack_two_layer", image_size=32, cameras=("top",), terminate_on_success=False)
    env.reset(seed=attrs["seed"])
    flags = [bool(env.step(a)[-1]["success"]) for a in np.asarray(ep.actions)[: step + 1]]
    assert flags[-1] and not any(flags[:-1])


def test_grasp_only_demonstrations_stop_once_the_expert_holds_the_cube(tmp_path):
    from r900ssl.sim import make_env as build

    full = config(tmp_path / "full", episodes=2, chunk=1, image_size=32, cameras=["top", "bottom"])
    grasp = config(tmp_path / "grasp", episodes=2, chunk=1, image_size=32, cameras=["top", "bottom"],
                   **{"expert.stop_after_grasp": True})  # fmt: skip
    generate(full), generate(grasp)
    whole, short = EpisodeReader(tmp_path / "full"), EpisodeReader(tmp_path / "grasp")
    for name in short.names():
        attrs, ep = short.attrs(name), short.load(name)
        assert attrs["subtask"] == "grasp" and attrs["success_sim"] is True and attrs["success"] is True
        # the same demonstration up to the grasp (same seed, same draws), then no transport and no stack
        grasped = attrs["success_step"] + 1
        assert len(ep.actions) < whole.attrs(name)["success_step"]  # it ends before the stack would be made
        np.testing.assert_array_equal(ep.actions[:grasped], whole.load(name).actions[:grasped])
        env = build("stack_two_layer", image_size=32, cameras=("bottom",), terminate_on_success=False)
        env.reset(seed=attrs["seed"])
        flags = [bool(env.step(a)[-1]["grasped"]) for a in np.asarray(ep.actions)[: attrs["success_step"] + 1]]
        assert flags[-1] and not any(flags[:-1])  # success_step is the grasp
    with pytest.raises(ConfigError, match="expert.stop_after_grasp=true judges episodes on stack_two_layer's grasp subtask"):
        generate(config(tmp_path / "ext", task="stack_extended", **{"expert.stop_after_grasp": True}))


def test_disturbed_demonstrations_record_the_expert_commands_and_the_disturbed_poses(tmp_path):
    clean = config(tmp_path / "clean", episodes=1, chunk=1, image_size=32, cameras=["top"])
    noisy = config(tmp_path / "noisy", episodes=1, chunk=1, image_size=32, cameras=["top"],
                   **{"expert.execution_noise": 0.003})  # fmt: skip
    generate(clean), generate(noisy)
    a, b = EpisodeReader(tmp_path / "clean"), EpisodeReader(tmp_path / "noisy")
    name = a.names()[0]
    ea, eb = a.load(name), b.load(name)
    # Until the hand first closes, the plan depends only on the untouched cube: the recorded commands are
    # the undisturbed expert's to the bit, while the arm (proprio) was moved off them.
    close = int(np.flatnonzero(np.asarray(ea.actions)[:, 4] < 0.05)[0])
    np.testing.assert_array_equal(ea.actions[:close], eb.actions[:close])
    assert np.abs(np.asarray(ea.proprio)[:close, :2] - np.asarray(eb.proprio)[:close, :2]).max() > 0.001
    assert json.loads((tmp_path / "noisy" / "settings.json").read_text())["expert"]["execution_noise"] == 0.003
