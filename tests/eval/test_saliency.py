"""FullGrad against pytorch-grad-cam, completeness, GroupNorm/ViT bias terms, task-area share."""

import numpy as np
import pytest
import timm
import torch
from torch import nn

from r900ssl.errors import DataError
from r900ssl.eval.saliency.fullgrad import FullGrad, ScalarTarget, area_fraction, bias_layers, task_area_share


def _tiny_resnet(num_classes=3):
    torch.manual_seed(0)
    net = timm.create_model(
        "resnet18",
        pretrained=False,
        num_classes=num_classes,
        layers=(1, 1, 1, 1),
        channels=(16, 32, 64, 128),
        stem_width=16,
    )
    # Non-trivial statistics and affine parameters, so the BatchNorm effective bias matters.
    for m in net.modules():
        if isinstance(m, nn.BatchNorm2d):
            m.running_mean.normal_(0, 0.2)
            m.running_var.uniform_(0.5, 2.0)
        if isinstance(m, (nn.BatchNorm2d, nn.GroupNorm)):
            m.weight.data.uniform_(0.5, 1.5)
            m.bias.data.normal_(0, 0.2)
    return net.eval()


def test_matches_pytorch_grad_cam_on_conv_bn_resnet():
    from pytorch_grad_cam import FullGrad as GradCamFullGrad
    from pytorch_grad_cam.utils.model_targets import ClassifierOutputTarget

    net = _tiny_resnet()
    x = torch.randn(2, 3, 40, 40)
    reference = GradCamFullGrad(net, [])(x, targets=[ClassifierOutputTarget(1)] * 2)
    ours = FullGrad(ScalarTarget(net, index=1), layers_from=net, layer_types=(nn.Conv2d, nn.BatchNorm2d))
    maps = ours(x, postprocess="gradcam").numpy()
    assert maps.shape == reference.shape == (2, 40, 40)
    np.testing.assert_allclose(maps, reference, atol=1e-5)


def test_completeness_is_exact_for_relu_conv_bn_net():
    net = _tiny_resnet()
    sides = FullGrad(ScalarTarget(net, index=2)).completeness(torch.randn(3, 3, 32, 32))
    torch.testing.assert_close(sides["input"] + sides["bias"], sides["output"], atol=1e-5, rtol=1e-4)
    # Both parts matter: neither alone explains the output.
    assert not torch.allclose(sides["input"], sides["output"], atol=1e-3)


def test_completeness_for_a_small_mlp_by_hand():
    # f(x) = w2 . relu(W1 x + b1) + b2  =>  f = x . grad_x f + b1 . grad_z1 f + b2
    torch.manual_seed(1)
    l1, l2 = nn.Linear(12, 7), nn.Linear(7, 1)
    model = nn.Sequential(nn.Flatten(), l1, nn.ReLU(), l2, nn.Flatten(0))
    x = torch.randn(4, 3, 2, 2)
    sides = FullGrad(model).completeness(x)
    pre = l1(x.flatten(1))
    grad_z1 = (pre > 0).float() * l2.weight  # (4, 7)
    expected_bias = (grad_z1 * l1.bias).sum(1) + l2.bias
    torch.testing.assert_close(sides["bias"], expected_bias.detach())
    torch.testing.assert_close(sides["input"] + sides["bias"], model(x).detach(), atol=1e-5, rtol=1e-5)


def test_group_norm_resnet_biases_are_used():
    from r900ssl.policies.obs_encoder import replace_batchnorm_with_groupnorm

    net = replace_batchnorm_with_groupnorm(_tiny_resnet())
    for m in net.modules():
        if isinstance(m, nn.GroupNorm):
            m.bias.data.normal_(0, 0.2)
    fullgrad = FullGrad(ScalarTarget(net, index=0), layers_from=net)
    gn_names = {n for n, m in net.named_modules() if isinstance(m, nn.GroupNorm)}
    assert gn_names and gn_names <= {n for n, _ in fullgrad.layers}
    terms = fullgrad.terms(torch.randn(1, 3, 32, 32))
    assert gn_names <= set(terms.spatial)
    # Conv/BN-only FullGrad (pytorch-grad-cam's choice) finds no bias here (timm convs have none):
    # it is input x gradient alone, a different map.
    conv_only = FullGrad(ScalarTarget(net, index=0), layers_from=net, layer_types=(nn.Conv2d, nn.BatchNorm2d))
    assert not conv_only.layers
    x = torch.randn(1, 3, 32, 32)
    assert (fullgrad(x) - conv_only(x)).abs().max() > 0.05


def test_vit_token_bias_terms_on_patch_grid():
    torch.manual_seed(0)
    vit = timm.create_model(
        "vit_tiny_patch16_224", pretrained=False, num_classes=0, img_size=32, patch_size=8, depth=1
    ).eval()
    for m in vit.modules():
        if isinstance(m, (nn.LayerNorm, nn.Linear)) and m.bias is not None:
            m.bias.data.normal_(0, 0.2)
    fullgrad = FullGrad(ScalarTarget(vit), layers_from=vit, num_prefix_tokens=vit.num_prefix_tokens)
    terms = fullgrad.terms(torch.randn(2, 3, 32, 32))
    token_layers = [n for n, m in fullgrad.layers if isinstance(m, (nn.LayerNorm, nn.Linear))]
    assert token_layers and set(token_layers) <= set(terms.spatial)
    for name in token_layers:
        assert terms.spatial[name].shape == (2, 4, 4)  # 32 px / 8 px patches
    maps = fullgrad(torch.randn(2, 3, 32, 32))
    assert maps.shape == (2, 32, 32) and float(maps.min()) >= 0 and float(maps.max()) <= 1.0 + 1e-6


def test_saliency_maps_shape_and_range():
    net = _tiny_resnet()
    maps = FullGrad(ScalarTarget(net, index=0))(torch.randn(3, 3, 36, 44))
    assert maps.shape == (3, 36, 44)
    assert torch.allclose(maps.amax(dim=(1, 2)), torch.ones(3), atol=1e-5)
    assert torch.allclose(maps.amin(dim=(1, 2)), torch.zeros(3), atol=1e-6)


def test_task_area_share_known_answer():
    saliency = np.zeros((40, 40))
    saliency[10:20, 10:20] = 1.0  # all mass in a 10 x 10 square
    saliency[30, 30] = 2.0  # plus a point with the mass of 2 pixels
    mask = np.zeros((40, 40), bool)
    mask[10:20, 10:15] = True  # half of the square: 50 of the 102 units
    assert task_area_share(saliency, mask) == pytest.approx(50 / 102)
    # A uniform map scores the mask's area fraction (the chance level).
    assert (
        task_area_share(np.ones((40, 40)), mask)
        == pytest.approx(area_fraction(mask))
        == pytest.approx(50 / 1600)
    )
    assert np.isnan(task_area_share(np.zeros((4, 4)), np.ones((4, 4), bool)))


def test_task_area_share_bad_input():
    with pytest.raises(DataError, match=r"saliency \(4, 4\) and mask \(4, 5\)"):
        task_area_share(np.ones((4, 4)), np.ones((4, 5), bool))
    with pytest.raises(DataError, match="boolean"):
        task_area_share(np.ones((4, 4)), np.ones((4, 4)))
    with pytest.raises(DataError, match="non-negative"):
        task_area_share(-np.ones((4, 4)), np.ones((4, 4), bool))


def test_bias_layers_lists_every_kind():
    model = nn.Sequential(
        nn.Conv2d(3, 4, 3),
        nn.GroupNorm(2, 4),
        nn.BatchNorm2d(4),
        nn.Flatten(),
        nn.LayerNorm(4 * 30 * 30),
        nn.Linear(3600, 2),
        nn.Linear(2, 1, bias=False),
    )
    kinds = [type(m).__name__ for _, m in bias_layers(model)]
    assert kinds == ["Conv2d", "GroupNorm", "BatchNorm2d", "LayerNorm", "Linear"]


def _idiap_post_process(input, eps=1e-6):
    """idiap/fullgrad-saliency, saliency/fullgrad.py, ``FullGrad._postProcess`` (transcribed)."""
    # Absolute value
    input = abs(input)
    # Rescale operations to ensure gradients lie between 0 and 1
    flatin = input.view((input.size(0), -1))
    temp, _ = flatin.min(1, keepdim=True)
    input = input - temp.unsqueeze(1).unsqueeze(1)
    flatin = input.view((input.size(0), -1))
    temp, _ = flatin.max(1, keepdim=True)
    input = input / (temp.unsqueeze(1).unsqueeze(1) + eps)
    return input


def _idiap_saliency(grd, bias_grad, im_size, align_corners=True):
    """idiap's ``FullGrad.saliency`` after the decomposition: ``grd`` = input-gradient x image,
    ``bias_grad`` = the per-layer bias-gradient terms (B, C, h, w)."""
    import torch.nn.functional as F

    gradient = _idiap_post_process(grd).sum(1, keepdim=True)
    cam = gradient
    for i in range(len(bias_grad)):
        if len(bias_grad[i].size()) == len(im_size):  # select only conv layers
            temp = _idiap_post_process(bias_grad[i])
            gradient = F.interpolate(temp, size=(im_size[2], im_size[3]), mode="bilinear", align_corners=align_corners)
            cam += gradient.sum(1, keepdim=True)
    return cam


def test_fullgrad_postprocessing_matches_the_official_implementation():
    net = _tiny_resnet()
    x = torch.randn(2, 3, 48, 48)
    fullgrad = FullGrad(ScalarTarget(net, index=1), layers_from=net, layer_types=(nn.Conv2d, nn.BatchNorm2d))
    t = fullgrad.terms(x)
    terms = list(t.spatial_channels.values())
    assert any(term.shape[-1] != 48 for term in terms)  # some maps are resized

    def minmax(cam):
        cam = cam[:, 0]
        cam = cam - cam.amin(dim=(1, 2), keepdim=True)
        return cam / (cam.amax(dim=(1, 2), keepdim=True) + 1e-7)

    official = minmax(_idiap_saliency(t.input, terms, x.size()))
    ours = fullgrad(x, postprocess="fullgrad")
    torch.testing.assert_close(ours, official, atol=1e-5, rtol=1e-5)
    # align_corners matters at these sizes: the test would see the other resize
    other = minmax(_idiap_saliency(t.input, terms, x.size(), align_corners=False))
    assert (other - official).abs().max() > 1e-3
