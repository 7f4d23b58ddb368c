"""What a CPU can prove of the GPU recipe: a compiled training step equals the eager one, and bf16
autocast training stays finite, for every objective.

One objective compiles through inductor, the backend a GPU run uses: with a cold inductor cache it builds
C++ kernels for minutes, so it carries its own timeout. The others trace through ``aot_eager``: the same
dynamo graph capture and AOT autograd split, run by eager kernels, in seconds.
"""

import pytest
import torch

from r900ssl.engine.trainer import Trainer, TrainerConfig, _StepCaller
from r900ssl.objectives import build_objective
from tests._helpers.objtools import SMALL, images, tiny_encoder

CASES = [("mae", "vit_tiny"), ("moco_v3", "vit_tiny"), ("dino", "vit_tiny")]
# (objective, encoder, backend): the one inductor build is MAE's, whose random masks also check
# inductor's fallback_random; a cold cache took 4-5 minutes of one core beside the suite.
COMPILE_CASES = [
    pytest.param("mae", "vit_tiny", "inductor", marks=pytest.mark.timeout(1200)),
    ("moco_v3", "vit_tiny", "aot_eager"),
    ("dino", "vit_tiny", "aot_eager"),
]


def _batch(name, b=4, seed=0):
    x = images(b, seed=seed)
    return {
        "mae": [x],
        "moco_v3": [x, x.flip(-1)],
        "dino": [x, x.flip(-1), images(b, 16, seed=seed + 1), images(b, 16, seed=seed + 2)],
    }[name]


def _build(name, encoder):
    return build_objective(name, tiny_encoder(encoder), **SMALL[name])


def _step(caller, objective, batch):
    torch.manual_seed(7)  # MAE's masks come from the global RNG
    loss = caller({"views": batch}, 0)["loss"]
    loss.backward()
    grads = {n: p.grad.clone() for n, p in objective.named_parameters() if p.grad is not None}
    return loss.detach(), grads


@pytest.mark.slow
@pytest.mark.parametrize(("name", "encoder", "backend"), COMPILE_CASES)
def test_compiled_training_step_gives_the_eager_loss_and_gradients(name, encoder, backend):
    import torch._inductor.config as inductor_config

    torch._dynamo.reset()
    eager, compiled = _build(name, encoder), _build(name, encoder)
    batch = _batch(name)
    loss_e, grads_e = _step(_StepCaller(eager), eager, batch)
    with inductor_config.patch(fallback_random=True):  # MAE's masks: the eager RNG in both runs
        loss_c, grads_c = _step(torch.compile(_StepCaller(compiled), backend=backend), compiled, batch)
    torch.testing.assert_close(loss_c, loss_e, atol=1e-5, rtol=1e-4)
    assert grads_c.keys() == grads_e.keys() and len(grads_e) > 10
    for key, g in grads_e.items():
        # Relative to the tensor's gradient norm (fused kernels sum in another order), plus an absolute
        # floor for gradients that are zero up to rounding (MoCo's final-norm bias: 3e-7, before a BN).
        diff, norm = float((grads_c[key] - g).norm()), float(g.norm())
        assert diff <= 1e-4 * norm + 1e-6, f"{key}: gradient difference {diff:.2e}, norm {norm:.2e}"


@pytest.mark.parametrize(("name", "encoder"), [*CASES, ("moco_v3", "resnet_tiny")])
def test_bf16_autocast_training_on_the_cpu_stays_finite(tmp_path, name, encoder):
    objective = _build(name, encoder)
    cfg = TrainerConfig(
        max_steps=4, lr=1e-3, weight_decay=0.04, log_every=2, ckpt_every=4, precision="bf16", device="cpu"
    )
    cfg.progress = False
    data = [{"views": _batch(name, seed=10 * i)} for i in range(4)]
    result = Trainer(objective, cfg, tmp_path, data).fit()
    assert result["step"] == 4 and torch.isfinite(torch.tensor(result["loss"]))
    assert all(torch.isfinite(p).all() for p in objective.parameters())
    assert all(p.dtype == torch.float32 for p in objective.parameters())  # autocast, weights stay fp32
