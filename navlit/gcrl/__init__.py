"""Chapter 6: goal-conditioned RL without goal rewards.

* :mod:`~navlit.gcrl.tabular` — a grid world where Q-learning with and without goal rewards, the
  one-step loss and tabular Floyd–Warshall RL can be watched exactly;
* :mod:`~navlit.gcrl.her_ddpg` — DDPG + HER, path rewards + one-step loss (Alg 3) and deep FWRL
  on the Fetch/Hand tasks, with workers (``torch.distributed``) and resumable checkpoints;
* :mod:`~navlit.gcrl.replay` (episode buffer, "future" relabelling), :mod:`~navlit.gcrl.losses`
  (eq 6.4, 6.8, 6.10, 6.11), :mod:`~navlit.gcrl.envs` (goal envs with an exact reward counter),
  :mod:`~navlit.gcrl.normalizer`, :mod:`~navlit.gcrl.dist`, :mod:`~navlit.gcrl.plots`.
"""

from .envs import TASKS, RewardCounter, make_env
from .her_ddpg import METHODS, Agent, HerConfig, evaluate, load_progress, rollout, thesis_formula, train
from .replay import EpisodeBuffer, sample_her

__all__ = ["TASKS", "RewardCounter", "make_env", "METHODS", "Agent", "HerConfig", "evaluate", "load_progress",
           "rollout", "thesis_formula", "train", "EpisodeBuffer", "sample_her"]
