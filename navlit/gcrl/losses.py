"""The loss terms of Chapter 6, as functions of Q values (torch tensors of shape (B, 1)).

Every term is a mean over the minibatch, and the critic's loss is the plain sum of the terms
that a method uses — the thesis' code sums batch means this way (Algorithm 3 writes the same
sum per sample).
"""

from __future__ import annotations

import torch

__all__ = ["clip_return", "ddpg_target", "critic_loss", "actor_loss", "step_loss", "fwrl_lower_loss",
           "fwrl_upper_loss"]


def clip_return(x: torch.Tensor, gamma: float) -> torch.Tensor:
    """Clip to the range of a sum of rewards in [−1, 0]: ``[−1/(1−γ), 0]``."""
    return torch.clamp(x, -1.0 / (1.0 - gamma), 0.0)


def ddpg_target(r: torch.Tensor, q_next_tgt: torch.Tensor, gamma: float) -> torch.Tensor:
    """``y = clip(r + γ Q_tgt(s', χ_tgt(s', g), g))``, the DDPG target of eq (6.4)."""
    return clip_return(r + gamma * q_next_tgt, gamma).detach()


def critic_loss(q: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """Eq (6.4): ``mean((Q_m(s, a, g) − y)²)``."""
    return ((q - y.detach()) ** 2).mean()


def actor_loss(q_pi: torch.Tensor, pi: torch.Tensor, action_l2: float, max_u: float = 1.0) -> torch.Tensor:
    """DDPG actor loss with HER's action penalty: ``−mean Q(s, χ(s, g), g) + λ mean (χ/max_u)²``."""
    return -q_pi.mean() + action_l2 * ((pi / max_u) ** 2).mean()


def step_loss(q_step: torch.Tensor, r_path: torch.Tensor) -> torch.Tensor:
    """One-step loss eq (6.8): ``mean((Q_m(s_t, a_t, g_{t+1}) − R^P(s_t, a_t))²)`` where
    ``g_{t+1}`` is the goal achieved by the step (Alg 3 line 17)."""
    return ((q_step - r_path.detach()) ** 2).mean()


def fwrl_lower_loss(q_tgt_tw: torch.Tensor, q_tgt_wf: torch.Tensor, q_m_tf: torch.Tensor,
                    gamma: float) -> torch.Tensor:
    """Eq (6.10): ``mean(ReLU[clip(Q_tgt(s_t,a_t,g_w) + Q_tgt(s_w,χ(s_w,g),g)) − Q_m(s_t,a_t,g)]²)``:
    the value to ``g`` is at least the value of a path through ``(s_w, g_w)``."""
    via = clip_return(q_tgt_tw + q_tgt_wf, gamma).detach()
    return torch.relu(via - q_m_tf).pow(2).mean()


def fwrl_upper_loss(q_m_tw: torch.Tensor, q_tgt_wf: torch.Tensor, q_tgt_tf: torch.Tensor,
                    gamma: float) -> torch.Tensor:
    """Eq (6.11): ``mean(ReLU[Q_m(s_t,a_t,g_w) + Q_tgt(s_w,χ(s_w,g),g) − clip(Q_tgt(s_t,a_t,g))]²)``:
    the value to the intermediate goal ``g_w`` is bounded above by the same inequality."""
    best = clip_return(q_tgt_tf, gamma).detach()
    return torch.relu(q_m_tw + q_tgt_wf.detach() - best).pow(2).mean()
