"""``python -m r900ssl.saliency policy_path=<policy.pt> demos=<episodes> [frames=4 output=saliency.png]``

FullGrad saliency maps of a policy's encoder + head (or of a bare encoder) on the frames of one
recorded episode, overlaid and saved as a PNG grid (optionally an mp4), plus ``saliency.json`` with
the share of saliency mass on the task area (cubes and gripper, from the simulator's segmentation of
the replayed episode). See docs/saliency.md.
"""

from __future__ import annotations

from omegaconf import DictConfig, OmegaConf

from r900ssl.cli import entry_point


@entry_point("saliency")
def main(cfg: DictConfig) -> None:
    from r900ssl.eval.saliency.run import run_saliency

    result = run_saliency(OmegaConf.to_container(cfg, resolve=True))
    share = result["task_area_share"]
    print(f"saliency grid: {cfg.output}  ({result['explained']})")
    if share is not None:
        ratio = result["share_over_area"]
        chance = f", {ratio:.2f}x chance" if ratio is not None else ""
        print(f"task-area share {share:.3f} (area fraction {result['area_fraction']:.3f}{chance})")
    elif result.get("replay"):
        print(f"no task-area share: {result['replay']['reason']}")


if __name__ == "__main__":
    main()
