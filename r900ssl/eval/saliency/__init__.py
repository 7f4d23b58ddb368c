"""FullGrad saliency of policies and encoders, and the share of saliency mass on the task area.

* :mod:`.fullgrad`: FullGrad with the bias terms of every layer kind (ViT, GroupNorm) and the
  task-area share;
* :mod:`.targets`: :class:`SaliencySetup`, what is explained (policies build theirs with
  ``Policy.saliency_target``; a bare encoder with :func:`encoder_setup`);
* :mod:`.replay`: task-area masks by replaying a recorded episode in the simulator;
* :mod:`.render`: overlays, grids, PNG and mp4 output;
* :mod:`.run`: the whole job behind ``python -m r900ssl.saliency`` (:func:`run_saliency`).
"""

from r900ssl.eval.saliency.fullgrad import (
    FullGrad,
    FullGradTerms,
    ScalarTarget,
    area_fraction,
    bias_layers,
    combined_map,
    effective_bias,
    task_area_share,
)
from r900ssl.eval.saliency.render import grid, mask_image, overlay, write_mp4, write_png
from r900ssl.eval.saliency.replay import Replay, replay_masks
from r900ssl.eval.saliency.run import Explainer, load_model, pick_steps, read_episode, run_saliency
from r900ssl.policies.saliency_target import (
    COMPONENTS,
    SaliencySetup,
    Select,
    component_indices,
    encoder_setup,
    paste_centre,
    resize_to,
)

__all__ = [
    "COMPONENTS",
    "Explainer",
    "FullGrad",
    "FullGradTerms",
    "Replay",
    "SaliencySetup",
    "ScalarTarget",
    "Select",
    "area_fraction",
    "bias_layers",
    "combined_map",
    "component_indices",
    "effective_bias",
    "encoder_setup",
    "grid",
    "load_model",
    "mask_image",
    "overlay",
    "paste_centre",
    "pick_steps",
    "read_episode",
    "replay_masks",
    "resize_to",
    "run_saliency",
    "task_area_share",
    "write_mp4",
    "write_png",
]
