import numpy as np
import pytest
import torch
from torchvision.transforms import functional as TF

from r900ssl.data.views import (
    IMAGENET_MEAN,
    IMAGENET_STD,
    BatchAugment,
    ColorAugment,
    adjust_hue,
    build_views,
    gaussian_blur,
    random_resized_crop_params,
)
from r900ssl.errors import ConfigError, DataError

OFF = ColorAugment(jitter_p=0.0, grayscale_p=0.0, blur_p=0.0, solarize_p=0.0)


def frame(seed=0, hw=(64, 85)):
    return np.random.default_rng(seed).integers(0, 256, (*hw, 3), dtype=np.uint8)


def normalise(x):
    mean = torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)
    return (x - mean) / std


def test_moco_v3_two_views_and_asymmetric_recipe():
    cpu, batch = build_views("moco_v3", image_size=32, seed=0)
    v1, v2 = cpu(frame())
    assert v1.shape == v2.shape == (3, 32, 32) and v1.dtype == torch.uint8
    assert not torch.equal(v1, v2)  # two independent crops
    a1, a2 = batch.augments
    assert (a1.blur_p, a1.solarize_p, a2.blur_p, a2.solarize_p) == (1.0, 0.0, 0.1, 0.2)
    assert (a1.brightness, a1.contrast, a1.saturation, a1.hue, a1.jitter_p, a1.grayscale_p) == (
        0.4,
        0.4,
        0.2,
        0.1,
        0.8,
        0.2,
    )
    assert cpu.views[0].scale == (0.08, 1.0) and cpu.views[0].flip_p == 0.5
    out = batch([torch.stack([v1] * 4), torch.stack([v2] * 4)])
    assert [tuple(o.shape) for o in out] == [(4, 3, 32, 32)] * 2 and out[0].dtype == torch.float32


def test_dino_multi_crop_shapes():
    cpu, batch = build_views("dino", image_size=48, n_local=3, local_size=16, seed=0)
    views = cpu(frame())
    assert [tuple(v.shape) for v in views] == [(3, 48, 48)] * 2 + [(3, 16, 16)] * 3
    assert [v.scale for v in cpu.views] == [(0.4, 1.0)] * 2 + [(0.05, 0.4)] * 3
    assert [a.blur_p for a in batch.augments] == [1.0, 0.1, 0.5] and batch.augments[1].solarize_p == 0.2
    out = batch([v[None] for v in views])
    assert [tuple(o.shape) for o in out] == [(1, 3, 48, 48)] * 2 + [(1, 3, 16, 16)] * 3


def test_mae_is_one_view_normalised_only():
    cpu, batch = build_views("mae", image_size=32, seed=0)
    view = cpu(frame())
    assert isinstance(view, torch.Tensor) and view.shape == (3, 32, 32)
    x = torch.stack([view, view])
    (out,) = batch([x])
    torch.testing.assert_close(out, normalise(x.float() / 255))


def test_unknown_recipe_and_bad_arguments():
    with pytest.raises(ConfigError, match="^unknown view recipe 'simclr'; choices: dino, mae, moco_v3$"):
        build_views("simclr")
    with pytest.raises(ConfigError, match="image_size=0, expected an integer >= 8"):
        build_views("mae", image_size=0)
    with pytest.raises(ConfigError, match="n_local=-1"):
        build_views("dino", n_local=-1)
    cpu, batch = build_views("mae", image_size=16)
    with pytest.raises(DataError, match=r"shape \(4, 4\), dtype uint8; expected \(H, W, 3\) uint8 RGB"):
        cpu(np.zeros((4, 4), np.uint8))
    with pytest.raises(DataError, match=r"batch view has shape \(2, 1, 4, 4\), expected \(B, 3, H, W\)"):
        batch([torch.zeros(2, 1, 4, 4)])


def test_seed_gives_the_same_views_cpu_and_batch():
    def run(seed):
        cpu, batch = build_views("moco_v3", image_size=32, seed=seed)
        views = [cpu(frame(i)) for i in range(6)]
        stacked = [torch.stack([v[k] for v in views]) for k in range(2)]
        return stacked, batch(stacked)

    (c1, b1), (c2, b2), (c3, b3) = run(0), run(0), run(1)
    assert all(torch.equal(x, y) for x, y in zip(c1 + b1, c2 + b2))
    assert not torch.equal(c1[0], c3[0]) and not torch.equal(b1[0], b3[0])


def test_random_resized_crop_respects_scale_and_ratio():
    rng = np.random.default_rng(0)
    for _ in range(300):
        top, left, h, w = random_resized_crop_params(rng, 256, 341, (0.08, 1.0), (3 / 4, 4 / 3))
        assert 0 <= top and top + h <= 256 and 0 <= left and left + w <= 341
        if (h, w) != (256, 341):  # not the fallback
            assert 0.07 <= h * w / (256 * 341) <= 1.01 and 0.74 <= w / h <= 1.35


def test_flip_happens_about_half_the_time():
    cpu, _ = build_views("mae", image_size=16, scale=(1.0, 1.0), seed=0)
    img = np.zeros((16, 16, 3), np.uint8)
    img[:, :8] = 255  # left half white
    left_white = [bool(cpu(img)[0, 0, 0] == 255) for _ in range(200)]
    assert 70 < sum(left_white) < 130


@pytest.mark.parametrize("name", ["moco_v3", "dino", "mae"])
def test_flip_p_zero_and_full_scale_keep_the_frame_where_it_is(name):
    # A square frame, scale (1, 1) and no flip: the crop is the whole frame, so the CPU part returns it
    # unchanged (photometric augmentations run in the batch part here).
    kw = {"dino": {"global_scale": (1.0, 1.0), "n_local": 0}}.get(name, {"scale": (1.0, 1.0)})
    cpu, _ = build_views(name, image_size=16, seed=0, flip_p=0.0, photometric="batch", **kw)
    img = frame(hw=(16, 16))
    for _ in range(20):
        views = cpu(img)
        for v in [views] if isinstance(views, torch.Tensor) else views:
            assert torch.equal(v, torch.from_numpy(img).permute(2, 0, 1))
    assert all(v.flip_p == 0.0 for v in cpu.views)
    with pytest.raises(ConfigError, match=r"^flip_p=1\.5, expected a probability in \[0, 1\]$"):
        build_views(name, flip_p=1.5)


def test_blur_matches_torchvision_gaussian_blur():
    x = torch.rand(3, 3, 20, 20)
    sigma = torch.tensor([0.3, 1.0, 2.0])
    ours = gaussian_blur(x, sigma)
    radius = 6  # ceil(3 * max sigma)
    for i in range(3):
        ref = TF.gaussian_blur(x[i], kernel_size=2 * radius + 1, sigma=float(sigma[i]))
        torch.testing.assert_close(ours[i], ref, atol=1e-5, rtol=0)


def test_hue_matches_torchvision_adjust_hue():
    x = torch.rand(4, 3, 10, 10)
    shifts = torch.tensor([-0.1, 0.0, 0.05, 0.3])
    ours = adjust_hue(x, shifts)
    for i in range(4):
        torch.testing.assert_close(ours[i], TF.adjust_hue(x[i], float(shifts[i])), atol=1e-5, rtol=0)


def test_grayscale_solarize_and_brightness_on_their_own():
    x = torch.randint(0, 256, (5, 3, 8, 8), dtype=torch.uint8)
    xf = x.float() / 255
    gray = BatchAugment([ColorAugment(**{**OFF.__dict__, "grayscale_p": 1.0})], seed=0)([x])[0]
    expect = (0.299 * xf[:, 0] + 0.587 * xf[:, 1] + 0.114 * xf[:, 2]).unsqueeze(1).expand(-1, 3, -1, -1)
    torch.testing.assert_close(gray, normalise(expect))
    solar = BatchAugment([ColorAugment(**{**OFF.__dict__, "solarize_p": 1.0})], seed=0)([x])[0]
    torch.testing.assert_close(solar, normalise(torch.where(x >= 128, 255 - x, x).float() / 255))
    bright_only = ColorAugment(
        **{**OFF.__dict__, "jitter_p": 1.0, "contrast": 0.0, "saturation": 0.0, "hue": 0.0}
    )
    out = BatchAugment([bright_only], seed=0)([x])[0] * torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)
    out = out + torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1)
    ratio = out[xf > 0.05] / xf[xf > 0.05]
    unclipped = out[xf > 0.05] < 0.999
    assert ratio[unclipped].min() >= 0.6 - 1e-4 and ratio[unclipped].max() <= 1.4 + 1e-4


def test_probabilities_are_per_sample():
    x = torch.full((400, 3, 4, 4), 200, dtype=torch.uint8)
    aug = ColorAugment(**{**OFF.__dict__, "solarize_p": 0.2})
    out = BatchAugment([aug], mean=(0, 0, 0), std=(1, 1, 1), seed=0)([x])[0]
    solarized = (out[:, 0, 0, 0] < 0.5).float().mean().item()
    assert 0.13 < solarized < 0.27


def test_batch_dict_and_float_input_are_accepted():
    _, batch = build_views("mae", image_size=8, seed=0)
    x = torch.rand(2, 3, 8, 8)
    keep = x.clone()
    out = batch({"views": [x], "key": ["a", "b"]})
    assert out["key"] == ["a", "b"] and out["views"][0].shape == (2, 3, 8, 8)
    assert torch.equal(x, keep)  # the caller's tensor is not changed in place


@pytest.mark.parametrize(
    "op, factor",
    [
        ("brightness", 1.3),
        ("brightness", 0.7),
        ("contrast", 1.4),
        ("contrast", 0.6),
        ("saturation", 1.2),
        ("saturation", 0.5),
        ("hue", 0.08),
        ("hue", -0.1),
    ],
)
def test_uint8_jitter_matches_torchvision_on_pil(op, factor):
    from PIL import Image

    from r900ssl.data.views import adjust_uint8

    img = cv2_smooth(frame(3, (32, 40)))
    ours = adjust_uint8(img, op, factor).astype(int)
    ref = np.asarray(getattr(TF, f"adjust_{op}")(Image.fromarray(img), factor)).astype(int)
    diff = np.abs(ours - ref)
    # PIL rounds differently (and keeps the hue in 8 bits with its own HSV); a few levels at most.
    assert diff.mean() < (1.5 if op != "hue" else 3.0) and np.percentile(diff, 99) <= (
        3 if op != "hue" else 12
    )


def cv2_smooth(img):
    import cv2

    return cv2.GaussianBlur(img, (7, 7), 2)


def test_cpu_photometric_placement_gives_augmented_uint8_views():
    cpu, batch = build_views("moco_v3", image_size=32, seed=0, photometric="cpu")
    assert cpu.photometric is not None and [a.blur_p for a in cpu.photometric] == [1.0, 0.1]
    assert batch.augments[0].jitter_p == 0.0  # the batch part only normalises
    img = frame(4)
    plain, _ = build_views("moco_v3", image_size=32, seed=0)
    a, b = cpu(img), plain(img)  # same seed, same crops; the photometric part changes the pixels
    assert a[0].shape == (3, 32, 32) and a[0].dtype == torch.uint8 and not torch.equal(a[0], b[0])
    again, _ = build_views("moco_v3", image_size=32, seed=0, photometric="cpu")
    assert all(torch.equal(x, y) for x, y in zip(a, again(img)))
    with pytest.raises(ConfigError, match="unknown photometric placement 'gpu'; choices: auto, batch, cpu"):
        build_views("dino", photometric="gpu")
    solar = ColorAugment(**{**OFF.__dict__, "solarize_p": 1.0})
    from r900ssl.data.views import photometric_uint8

    x = frame(5, (8, 8))
    np.testing.assert_array_equal(
        photometric_uint8(x, solar, np.random.default_rng(0)), np.where(x >= 128, 255 - x, x)
    )


def test_batch_part_result_does_not_depend_on_chunking_or_batch_mates():
    _, batch = build_views("dino", image_size=16, n_local=1, local_size=8, seed=0)
    x = torch.randint(0, 256, (20, 3, 16, 16), dtype=torch.uint8)
    outs = []
    for chunk in (8, 1000):  # the CPU path works in chunks; a GPU takes the whole batch
        batch.cpu_chunk = chunk
        batch.seed(5)
        outs.append(batch([x, x]))
    assert all(torch.equal(a, b) for a, b in zip(*outs))


def test_batch_augment_moves_between_devices_like_any_module():
    # nn.Module.to() calls self._apply(fn): a method of that name on the module would break .to(device).
    import torch

    from r900ssl.data.views import build_views

    for name in ("moco_v3", "dino", "mae"):
        _, batch_augment = build_views(name, image_size=32)
        assert batch_augment.to(torch.device("cpu")) is batch_augment
        batch_augment.to(torch.float32)


def test_photometric_auto_follows_the_training_device(caplog, monkeypatch):
    import logging

    from r900ssl.data.views import resolve_photometric

    assert resolve_photometric("auto", "cpu") == "cpu" and resolve_photometric("auto", "cuda") == "batch"
    assert resolve_photometric("batch", "cpu") == "batch" and resolve_photometric("cpu", "cuda") == "cpu"
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert resolve_photometric("auto", "auto") == "cpu"
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    assert resolve_photometric("auto", "auto") == "batch"
    with pytest.raises(ConfigError, match="unknown training device 'tpu'; choices: auto, cpu, cuda"):
        resolve_photometric("auto", "tpu")
    with caplog.at_level(logging.INFO, logger="r900ssl.data.views"):
        cpu, batch = build_views("moco_v3", image_size=16, seed=0, photometric="auto", device="cpu")
    assert cpu.photometric is not None and batch.augments[0].jitter_p == 0.0
    assert "photometric augmentations in the cpu part (photometric=auto, training device cpu)" in caplog.text
    cpu, batch = build_views(
        "dino", image_size=16, n_local=1, local_size=8, photometric="auto", device="cuda"
    )
    assert cpu.photometric is None and batch.augments[0].jitter_p == 0.8
    cpu, batch = build_views("mae", image_size=16, photometric="auto", device="cpu")  # nothing to place
    assert cpu.photometric is None and batch.augments[0].jitter_p == 0.0


def test_pretrain_config_defaults_to_photometric_auto_on_the_trainer_device():
    from omegaconf import OmegaConf

    from r900ssl.cli import CONFIG_DIR

    views = OmegaConf.load(f"{CONFIG_DIR}/pretrain.yaml").views
    assert views.photometric == "auto" and OmegaConf.to_container(views)["device"] == "${trainer.device}"


def reference_crop_view(img, rng, size, scale, ratio=(3 / 4, 4 / 3)):
    """The crop/flip of one view as first written: copying resize, copying flip (numpy slicing)."""
    import cv2

    top, left, h, w = random_resized_crop_params(rng, img.shape[0], img.shape[1], scale, ratio)
    interp = cv2.INTER_AREA if min(h, w) >= 2 * size else cv2.INTER_LINEAR
    out = cv2.resize(
        np.ascontiguousarray(img[top : top + h, left : left + w]), (size, size), interpolation=interp
    )
    return out[:, ::-1].copy() if rng.random() < 0.5 else out


@pytest.mark.parametrize(
    "name,kw", [("moco_v3", {}), ("moco_v3", {"photometric": "cpu"}), ("dino", {"n_local": 2}), ("mae", {})]
)
def test_write_views_gives_the_views_and_draws_of_call(name, kw):
    """The loader's fast path (views written into batch planes) equals the per-sample tensors,
    view for view, for the same seed: same crops, flips and photometric draws, same pixels."""
    a, _ = build_views(name, image_size=48, seed=3, **kw)
    b, _ = build_views(name, image_size=48, seed=3, **kw)
    sizes = b.sizes
    for i, hw in enumerate([(64, 85), (200, 150), (64, 85), (120, 256)]):  # large frames: INTER_AREA crops
        img = frame(10 + i, hw)
        want = a(img)
        want = want if isinstance(want, tuple) else (want,)
        planes = [np.full((3, s, s), 7, np.uint8) for s in sizes]
        b.write_views(img, planes)
        assert len(want) == len(planes)
        for w, p in zip(want, planes):
            np.testing.assert_array_equal(w.numpy(), p)
    assert a.rng.random() == b.rng.random()  # the streams stayed in step


def test_crop_view_matches_the_resize_and_flip_reference():
    """The one-warp crop/flip gives the pixels of cv2.resize + flip to within 1 grey level (exactly
    for box-filtered crops), from the same random stream: the same crops and flips."""
    cpu, _ = build_views("moco_v3", image_size=40, seed=5)
    rng = np.random.default_rng(5)
    diffs = []
    for i in range(40):
        img = frame(i, (70, 99) if i % 2 else (180, 240))  # bilinear and box-filtered crops
        for v in cpu(img):
            got = v.permute(1, 2, 0).numpy().astype(int)
            want = reference_crop_view(img, rng, 40, (0.08, 1.0)).astype(int)
            assert np.abs(got - want).max() <= 1
            diffs.append(np.abs(got - want).mean())
    assert np.mean(diffs) < 0.3 and max(diffs) > 0  # rounding differences only, in some views


def test_crop_params_draw_what_uniform_and_integers_draw():
    """The crop draws, written with ``rng.random()`` and ``rng.integers(n)``, are the numbers of
    ``rng.uniform(lo, hi)`` and ``rng.integers(0, n)`` (the transcription of torchvision's get_params),
    so a seed gives the crops it gave before."""
    import math

    def with_uniform(rng, height, width, scale, ratio):
        area = height * width
        log_ratio = (math.log(ratio[0]), math.log(ratio[1]))
        for _ in range(10):
            target_area = area * rng.uniform(scale[0], scale[1])
            aspect = math.exp(rng.uniform(log_ratio[0], log_ratio[1]))
            w = round(math.sqrt(target_area * aspect))
            h = round(math.sqrt(target_area / aspect))
            if 0 < w <= width and 0 < h <= height:
                return int(rng.integers(0, height - h + 1)), int(rng.integers(0, width - w + 1)), h, w
        return None  # the fallback draws nothing more

    a, b = np.random.default_rng(11), np.random.default_rng(11)
    shapes = [(256, 455), (64, 85), (200, 150), (256, 256), (30, 400)]
    scales = [(0.08, 1.0), (0.05, 0.4), (0.4, 1.0), (0.2, 1.0)]
    for i in range(20000):
        hw, scale = shapes[i % len(shapes)], scales[i % len(scales)]
        want = with_uniform(a, *hw, scale, (3 / 4, 4 / 3))
        got = random_resized_crop_params(b, *hw, scale, (3 / 4, 4 / 3))
        if want is not None:
            assert got == want
    assert a.random() == b.random()  # the streams stayed in step
