"""On-disk cache of frozen-encoder features for a fixed demonstration set.

BC-GMM on a frozen encoder (R900: 50,000 iterations) needs each frame's feature only once: the cache
runs the encoder over every frame of every episode once, stores ``(n_e, D)`` float32 features per
episode and reuses them across runs. The cache key is a sha256 over

- the encoder: architecture spec and every weight tensor (:func:`weights_fingerprint`), so a changed
  or re-trained checkpoint never hits an old entry, even under the same file name;
- the data: for every episode its file path, file size and modification time (ns) and its name;
- the preprocessing: camera, dataset image size, the encoder's input size and normalisation.

One entry is one file ``<cache_dir>/<key[:24]>.pt`` (written atomically) holding the full key, so a
hash-prefix collision is detected instead of silently served.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import torch
from tqdm.auto import tqdm

from r900ssl.errors import DataError
from r900ssl.io import atomic_torch_save, safe_torch_load
from r900ssl.policies.dataset import DemoDataset
from r900ssl.policies.frozen import PolicyEncoder

CACHE_FORMAT = "r900ssl.features/1"


def data_fingerprint(dataset: DemoDataset) -> list[list]:
    """What identifies the data: ``[path, size, mtime_ns, episode]`` per episode (no hashing of GBs); a
    LeRobot folder is stamped by its ``meta/info.json`` (rewritten on every saved episode), and a LeRobot /
    robomimic episode also by its key map's camera."""
    rows = []
    for ep in dataset.episodes:
        if os.path.exists(ep.path):
            stamp = os.path.join(ep.path, "meta", "info.json") if os.path.isdir(ep.path) else ep.path
            st = os.stat(stamp)
            row = [os.path.abspath(ep.path), st.st_size, st.st_mtime_ns, ep.name]
            rows.append(row + [ep.source["top"]] if getattr(ep, "source", None) else row)
        else:  # in-memory episodes: hash the content itself
            h = hashlib.sha256(ep.actions.tobytes() + ep.proprio.tobytes())
            if ep.frames is not None:
                h.update(ep.frames.tobytes())
            rows.append([ep.path, h.hexdigest(), ep.name])
    return rows


def cache_key(encoder: PolicyEncoder, dataset: DemoDataset) -> str:
    enc = encoder.encoder
    preprocessing = {
        "camera": dataset.camera,
        "dataset_image_size": dataset.image_size,
        "encoder_image_size": enc.image_size,
        "mean": list(enc.mean),
        "std": list(enc.std),
    }
    blob = json.dumps(
        {"format": CACHE_FORMAT, "encoder": encoder.fingerprint(), "data": data_fingerprint(dataset),
         "preprocessing": preprocessing},
        sort_keys=True,
    )
    return hashlib.sha256(blob.encode()).hexdigest()


@torch.no_grad()
def compute_features(encoder: PolicyEncoder, dataset: DemoDataset, batch_size: int = 64) -> list[torch.Tensor]:
    """Encoder features of every frame, one ``(n_e, D)`` float32 CPU tensor per episode."""
    was_training = encoder.training
    encoder.eval()
    out = []
    try:
        for e in tqdm(range(len(dataset.episodes)), desc="encoding frames", unit="episode", disable=None):
            frames = dataset.frames(e)
            chunks = [encoder.encode_uint8(torch.from_numpy(frames[i : i + batch_size])).float().cpu()
                      for i in range(0, len(frames), batch_size)]
            out.append(torch.cat(chunks))
    finally:
        encoder.train(was_training)
    return out


class FeatureCache:
    """``FeatureCache(dir).get(encoder, dataset)`` -> per-episode features, computing them on a miss.

    >>> feats = FeatureCache("outputs/feature_cache").get(policy.encoder, train_set)  # doctest: +SKIP
    >>> train_set.attach_features(feats)                                              # doctest: +SKIP
    """

    def __init__(self, cache_dir: str | os.PathLike, batch_size: int = 64):
        self.dir = Path(cache_dir)
        self.batch_size = int(batch_size)
        self.last_hit: bool | None = None  # whether the last get() was served from disk

    def path_for(self, key: str) -> Path:
        return self.dir / f"{key[:24]}.pt"

    def get(self, encoder: PolicyEncoder, dataset: DemoDataset) -> list[torch.Tensor]:
        key = cache_key(encoder, dataset)
        path = self.path_for(key)
        cached = self._read(path, key)
        if cached is not None:
            self.last_hit = True
            return cached
        features = compute_features(encoder, dataset, self.batch_size)
        self._write(path, key, features, dataset)
        self.last_hit = False
        return features

    def _read(self, path: Path, key: str) -> list[torch.Tensor] | None:
        if not path.is_file():
            return None
        try:
            entry = safe_torch_load(path, map_location="cpu")
        except DataError:  # a corrupt cache entry is recomputed, never trusted
            return None
        if not isinstance(entry, dict) or entry.get("key") != key:
            return None
        return list(entry["features"])

    def _write(self, path: Path, key: str, features: list[torch.Tensor], dataset: DemoDataset) -> None:
        self.dir.mkdir(parents=True, exist_ok=True)
        entry = {"format": CACHE_FORMAT, "key": key, "features": features,
                 "episodes": [ep.key for ep in dataset.episodes]}
        try:
            atomic_torch_save(entry, path)
        except OSError as err:
            raise DataError(f"cannot write the feature cache {str(path)!r}: {err}") from None
