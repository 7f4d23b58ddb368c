"""A short CPU pre-training must beat a randomly initialised encoder on cube-position bins.

Small on purpose: 32-px synthetic frames (a coloured square on a noisy plate), the tiny encoders, batch 16.
The random baseline gets BatchNorm statistics of the same frames (r900ssl.eval.knn.calibrate_batchnorm),
so only learned weights count.

Only MoCo v3 is here. Measured at this scale (docs/pretrain.md): DINO with its smoke head (K = 64) learns for
~50 steps and then collapses to the uniform output (loss -> log K, teacher entropy -> log K) on both tiny
encoders, so its k-NN stays at the random level after 150-300 steps; MAE's features stay at chance after 150
steps (class token and mean-pooled tokens alike). A second round (docs/findings.md, "Why DINO and MAE are
not in the k-NN test") tried 23 DINO settings (centre and teacher momentum, temperatures, lr, crops, head
size, BN in the head, norm_last_layer, student vs teacher) and 4 MAE settings (norm-pix loss, decoder, lr,
class token vs mean-pooled patch tokens) for 150-300 steps: the best DINO run reached 0.163 vs 0.126 random
(1.4 standard errors of the 135 test frames), no MAE run beat random. Asserting that they beat random would
assert noise.
"""

import pytest

from r900ssl.pretrain import run

CASES = {"moco_v3": ("moco_r18", "resnet_tiny", 150, [])}


@pytest.mark.slow
@pytest.mark.parametrize("objective", list(CASES))
def test_pretraining_beats_a_random_encoder_on_position_bins(compose_pretrain, tmp_path, objective):
    cell, encoder, steps, extra = CASES[objective]
    result = run(
        compose_pretrain(
            f"+experiment={cell}", "trainer=cpu_smoke", f"encoder={encoder}", "encoder.image_size=32",
            "frames.synthetic_size=32", f"trainer.max_steps={steps}", "trainer.log_every=50", "knn.enabled=true",
            f"run_dir={tmp_path}", *extra,
        )
    )  # fmt: skip
    assert result["knn_trained"] > result["knn_random"] + 0.05, result
