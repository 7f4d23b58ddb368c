"""scripts/probe_localisation.py: the localisation screen, its relighting and its one-line errors."""

import json

import numpy as np
import pytest

from tests._helpers.scripts import load_script


@pytest.fixture(scope="module")
def probe():
    return load_script("probe_localisation")


def test_relight_scales_each_frame_by_its_own_gains_within_the_amplitude(probe):
    rng = np.random.default_rng(0)
    frames = rng.integers(40, 160, (6, 8, 8, 3), dtype=np.uint8)
    assert probe.relight(frames, 0.0) is frames
    lit = probe.relight(frames, 0.3, seed=1)
    assert lit.shape == frames.shape and lit.dtype == np.uint8
    ratio = lit.astype(np.float64) / frames
    assert ratio.min() >= 0.7**2 - 0.02 and ratio.max() <= 1.3**2 + 0.02
    # one gain per frame and channel: within a frame's channel the ratio is constant (up to rounding)
    per_channel = ratio.reshape(6, -1, 3)
    assert np.ptp(per_channel, axis=1).max() < 0.03
    assert np.ptp(per_channel.mean(1), axis=0).min() > 0.01  # frames differ from each other
    np.testing.assert_array_equal(probe.relight(frames, 0.3, seed=1), lit)  # seeded
    with pytest.raises(SystemExit, match=r"--relight must be in \[0, 1\), got 1.5"):
        probe.relight(frames, 1.5)


def test_the_probe_prints_the_guess_each_readout_and_raw_pixels(probe, capsys):
    probe.main(["--encoders", "vit_tiny=none", "--size", "64", "--n", "24", "--train", "16",
                "--task", "stack_two_layer", "--camera", "bottom", "--relight", "0.2"])  # fmt: skip
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    names = [r.get("features") for r in rows]
    assert names[:5] == ["mean start (guess)", "vit_tiny random pooled", "vit_tiny random gap",
                         "vit_tiny random spatial", "raw pixels"]  # fmt: skip
    assert 5.0 < rows[0]["mm"] < 60.0  # the cubes start within the 15 cm plate
    assert all(np.isfinite(r["mm"]) and r["mm"] > 0 for r in rows[:5])
    assert rows[-1]["relight"] == 0.2 and rows[-1]["size"] == 64


def test_the_attention_readout_row_and_the_sincos_control(probe, capsys):
    probe.main(["--encoders", "vit_tiny=none+sincos", "--size", "64", "--n", "24", "--train", "16",
                "--task", "stack_two_layer", "--camera", "bottom", "--attention-steps", "20"])  # fmt: skip
    rows = {r["features"]: r["mm"] for r in map(json.loads, capsys.readouterr().out.splitlines()) if "features" in r}
    assert {"vit_tiny random+sincos attention", "vit_tiny random+sincos spatial"} <= set(rows)
    assert np.isfinite(rows["vit_tiny random+sincos attention"]) and rows["vit_tiny random+sincos attention"] > 0


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--encoders", "vit_tiny"], "an encoder is name=checkpoint or name=none, got 'vit_tiny'"),
        (["--encoders", "vit_tiny=none", "--n", "10", "--train", "10"], r"--train must be between 0 and --n \(10\)"),
        (["--encoders", "vit_tiny=none", "--attention-steps", "-1"], "--attention-steps must be >= 0, got -1"),
    ],
)
def test_bad_arguments_stop_with_one_line(probe, argv, message):
    with pytest.raises(SystemExit, match=message):
        probe.main(argv)


def _primal_ridge_error(x, y, n_train, alphas=(1e-3, 1e-2, 1e-1, 1, 10, 100)):
    """The probe's ridge, always in the primal form (the reference for its dual form)."""
    mu, sd = x[:n_train].mean(0), x[:n_train].std(0) + 1e-6
    z = np.concatenate([(x - mu) / sd, np.ones((len(x), 1))], 1)
    fit = int(n_train * 0.8)

    def solve(a, n):
        return np.linalg.solve(z[:n].T @ z[:n] + a * np.eye(z.shape[1]), z[:n].T @ y[:n])

    best = min(alphas, key=lambda a: np.abs(z[fit:n_train] @ solve(a, fit) - y[fit:n_train]).mean())
    return float(np.abs(z[n_train:] @ solve(best, n_train) - y[n_train:]).mean())


def test_ridge_on_more_features_than_frames_equals_the_primal_form(probe):
    rng = np.random.default_rng(0)
    y = rng.normal(size=(40, 4))
    wide = np.concatenate([y @ rng.normal(size=(4, 10)), rng.normal(size=(40, 40))], 1)  # 50 features, 32 rows
    err = probe.ridge_error(wide, y, 32)
    assert err == pytest.approx(_primal_ridge_error(wide, y, 32), rel=1e-6)
    assert err < 0.5 * np.abs(y[32:] - y[:32].mean(0)).mean()  # the features hold y
