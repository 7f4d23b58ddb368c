import numpy as np
import pytest
import torch
import torch.nn.functional as F

from r900ssl.data.synthetic import square_frames
from r900ssl.errors import ConfigError
from r900ssl.eval.knn import extract_features, knn_accuracy, knn_predict, labelled_frames


def _knn_transcribed(train, labels, test, k, T, C):
    """DINO eval_knn.knn_classifier, one test sample at a time."""
    out = []
    for x in test:
        sims = train @ x
        top = torch.topk(sims, k)
        votes = torch.zeros(C)
        for s, i in zip(top.values, top.indices):
            votes[labels[i]] += torch.exp(s / T)
        out.append(int(votes.argmax()))
    return torch.tensor(out)


def test_knn_predict_matches_the_weighted_vote_transcription():
    g = torch.Generator().manual_seed(0)
    train = F.normalize(torch.randn(60, 8, generator=g), dim=1)
    labels = torch.randint(0, 4, (60,), generator=g)
    test = F.normalize(torch.randn(25, 8, generator=g), dim=1)
    got = knn_predict(train, labels, test, k=7, temperature=0.07, num_classes=4)
    assert torch.equal(got, _knn_transcribed(train, labels, test, 7, 0.07, 4))


def test_square_frames_are_deterministic_and_balanced():
    a, la = square_frames(90, size=32, grid=3, seed=4)
    b, lb = square_frames(90, size=32, grid=3, seed=4)
    assert a.shape == (90, 32, 32, 3) and a.dtype == np.uint8
    assert np.array_equal(a, b) and np.array_equal(la, lb)
    assert np.bincount(la, minlength=9).tolist() == [10] * 9
    with pytest.raises(ConfigError, match="unknown k-NN frame source 'video'; choices: sim, squares"):
        labelled_frames("video", 4, image_size=32, grid=3, seed=0)


class WhereIsTheSquare(torch.nn.Module):
    """An encoder that knows the answer: features = centroid of the most saturated pixels."""

    image_size = 32

    def preprocess(self, images):
        return torch.as_tensor(images).float()

    def forward(self, x):
        sat = x.max(-1).values - x.min(-1).values  # (B, H, W)
        w = (sat > 60).float()
        ys, xs = torch.meshgrid(torch.arange(x.shape[1]), torch.arange(x.shape[2]), indexing="ij")
        n = w.sum((1, 2)).clamp(min=1)
        cy, cx = (w * ys).sum((1, 2)) / n, (w * xs).sum((1, 2)) / n
        angle = (
            torch.stack([cy, cx], 1) / x.shape[1] * torch.pi / 2
        )  # positive quadrant: cosine keeps distance
        return torch.cat([torch.cos(angle), torch.sin(angle)], 1)


def test_an_encoder_that_sees_the_position_scores_high_and_mode_is_restored():
    train, test = square_frames(180, size=32, seed=1), square_frames(90, size=32, seed=2)
    oracle = WhereIsTheSquare()
    oracle.train()
    assert knn_accuracy(oracle, *train, *test, k=5) > 0.8
    assert oracle.training
    feats = extract_features(oracle, test[0][:4])
    assert torch.allclose(feats.norm(dim=1), torch.ones(4))


def test_calibrate_batchnorm_estimates_statistics_of_the_given_frames():
    from r900ssl.encoders import build_encoder
    from r900ssl.eval.knn import calibrate_batchnorm

    enc = build_encoder("resnet_tiny", image_size=32)
    frames, _ = square_frames(48, size=32, seed=3)
    calibrate_batchnorm(enc, frames, batch_size=16)
    x = enc.preprocess(frames)
    assert not enc.training and enc.backbone.bn1.momentum == 0.1
    with torch.no_grad():
        first = enc.backbone.bn1.running_mean
        expected = enc.backbone.conv1(x).mean((0, 2, 3))  # cumulative average over equal-sized batches
    assert torch.allclose(first, expected, atol=1e-4)
