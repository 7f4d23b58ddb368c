"""``python -m r900ssl.evaluate policy_checkpoint=<policy.pt> task=stack_two_layer n_rollouts=20 workers=2``.

R900 Sec. IV-C's evaluation of one policy:

- PE on held-out demonstrations (by default the validation episodes of the policy's own training run,
  rebuilt from the split recorded in its checkpoint), in env units;
- success rates over ``n_rollouts`` seeded rollouts with 95 % Wilson intervals, rollouts in parallel
  worker processes; a worker crash is reported with its seed;
- ``results.json``, ``results.md``, ``success_map.png`` (and ``videos/``) in the run folder.

``python -m r900ssl.evaluate --help`` lists every option.
The work is :func:`r900ssl.eval.evaluate.evaluate`.
"""

from __future__ import annotations

from omegaconf import DictConfig

from r900ssl.cli import entry_point


@entry_point("evaluate")
def main(cfg: DictConfig) -> None:
    from r900ssl.eval.evaluate import evaluate

    evaluate(cfg)


if __name__ == "__main__":
    main()
