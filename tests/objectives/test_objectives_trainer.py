"""Each objective trains through the one Trainer on tiny encoders, and a resumed run equals an uninterrupted one."""

import pytest
import torch

from r900ssl.engine.trainer import Trainer, TrainerConfig
from r900ssl.objectives import build_objective
from tests._helpers.objtools import SMALL, images, tiny_encoder

CASES = [
    ("mae", "vit_tiny"),
    ("moco_v3", "vit_tiny"),
    ("moco_v3", "resnet_tiny"),
    ("dino", "vit_tiny"),
    ("dino", "resnet_tiny"),
]


def _batches(name, n=4, b=4):
    out = []
    for i in range(n):
        x = images(b, seed=10 * i)
        views = {
            "mae": [x],
            "moco_v3": [x, x.flip(-1)],
            "dino": [x, x.flip(-1), images(b, 16, seed=10 * i + 1), images(b, 16, seed=10 * i + 2)],
        }[name]
        out.append({"views": views})
    return out


def _config(**kw):
    base = {"max_steps": 4, "lr": 1e-3, "weight_decay": 0.04, "log_every": 2, "ckpt_every": 2}
    base.update(progress=False, device="cpu")
    return TrainerConfig(**{**base, **kw})


@pytest.mark.parametrize(("name", "encoder"), CASES)
def test_objective_trains_through_the_trainer(tmp_path, name, encoder):
    objective = build_objective(name, tiny_encoder(encoder), **SMALL[name])
    before = {k: v.clone() for k, v in objective.export_encoder().state_dict().items()}
    wd_end = 0.4 if name == "dino" else None  # DINO's cosine weight decay 0.04 -> 0.4
    result = Trainer(objective, _config(weight_decay_end=wd_end), tmp_path, _batches(name)).fit()
    assert result["step"] == 4 and torch.isfinite(torch.tensor(result["loss"]))
    assert (tmp_path / "checkpoints" / "last.pt").exists()
    after = objective.export_encoder().state_dict()
    assert any(not torch.equal(before[k], after[k]) for k in before)  # the exported encoder learnt
    if name == "dino":
        assert result["weight_decay"] > 0.04 and result["teacher_temp"] == pytest.approx(0.04)
    if name == "moco_v3":
        assert 0.99 < result["momentum"] < 1.0


class _Interrupt(Exception):
    pass


@pytest.mark.parametrize("name", ["dino", "mae"])
def test_resume_equals_uninterrupted(tmp_path, name):
    # DINO has the most state outside the weights (teacher, centre, momentum, frozen last layer);
    # MAE draws its masks from the global RNG the trainer checkpoints.
    def build():
        extra = {"freeze_last_layer_steps": 1} if name == "dino" else {}
        return build_objective(name, tiny_encoder("vit_tiny"), **{**SMALL[name], **extra})

    full = build()
    Trainer(full, _config(), tmp_path / "full", _batches(name)).fit()

    data = _batches(name)

    def crash_at_third_batch():
        for i, batch in enumerate(data):
            if i == 2:
                raise _Interrupt
            yield batch

    with pytest.raises(_Interrupt):
        Trainer(build(), _config(), tmp_path / "cut", crash_at_third_batch).fit()
    resumed = build()
    Trainer(resumed, _config(), tmp_path / "cut", data).fit()
    a, b = full.state_dict(), resumed.state_dict()
    assert a.keys() == b.keys()
    for key in a:
        assert torch.allclose(a[key], b[key], atol=1e-6), key


@pytest.mark.parametrize("name", ["mae", "moco_v3", "dino"])
def test_bf16_autocast_step_has_a_float32_finite_loss(name):
    objective = build_objective(name, tiny_encoder("vit_tiny"), **SMALL[name])
    with torch.autocast("cpu", dtype=torch.bfloat16):
        loss = objective.training_step(_batches(name, n=1)[0], 0)["loss"]
    assert loss.dtype == torch.float32 and torch.isfinite(loss)
    loss.backward()
    grads = [p.grad for p in objective.parameters() if p.grad is not None]
    assert grads and all(torch.isfinite(g).all() for g in grads)
