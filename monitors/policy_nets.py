"""Custom SB3 policies for the twin-actuator env (config ``policy: LaneSymmetricPolicy``, PPO).

The plant is symmetric under swapping the actuators: observation features (lvdt_1, lvdt_2), (dP_1,
dP_2), (current_1, current_2), (mode_1, mode_2) trade places and actions 1 and 2 swap. A plain MLP
has to learn each lane's isolation rule separately from few OMF flights (the first PPO runs found
the oscillations but passivated the wrong lane in 6 of 7 detections). ``LaneSymmetricPolicy`` builds
the symmetry in: one shared "lane" network reads the window from a lane's point of view (its own
LVDT, pressure difference, current and mode, then the other lane's, then the surface command) and
gives z_1, z_2; the logit of "passivate k" is one head on (z_k, z_other), the logit of "keep" and the
value are heads on the symmetric (z_1 + z_2, (z_1 - z_2)^2). Swapping the lanes swaps the two
passivation probabilities and leaves keep and the value alone (up to VecNormalize's per-feature
statistics, which are alike for the two lanes), and every OMF flight trains both lanes' rule.
"""
from __future__ import annotations

import math

import torch
from stable_baselines3.common.policies import ActorCriticPolicy
from torch import nn

from hydro_env.env_core import N_FEATURES

from .base import COMMAND, CURRENT, DELTA_P, LVDT, MODE


def _lane_view(own: int) -> tuple[int, ...]:
    """A frame's feature columns as seen from lane ``own`` (0 or 1): its LVDT, dP, current and
    mode, the other lane's, then the surface command."""
    other = 1 - own
    return tuple(c[k] for k in (own, other) for c in (LVDT, DELTA_P, CURRENT, MODE)) + (COMMAND,)


LANE_VIEW = (_lane_view(0), _lane_view(1))
assert LANE_VIEW == ((0, 2, 4, 7, 1, 3, 5, 8, 6), (1, 3, 5, 8, 0, 2, 4, 7, 6))


def _mlp(sizes, act) -> nn.Sequential:
    layers = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(a, b), act()]
    return nn.Sequential(*layers)


class LaneSymmetricExtractor(nn.Module):
    """The ``mlp_extractor``: latent_pi is the three action logits, latent_vf a symmetric latent."""

    def __init__(self, features_dim: int, lane_arch=(64, 64), head_hidden: int = 64, activation_fn=nn.Tanh):
        super().__init__()
        if features_dim % N_FEATURES:
            raise ValueError(f"LaneSymmetricPolicy needs window_frames x {N_FEATURES} observation values "
                             f"(frame_stack 1), got {features_dim}")
        self.window = features_dim // N_FEATURES
        self.register_buffer("view", torch.tensor(LANE_VIEW, dtype=torch.long), persistent=False)
        h = list(lane_arch)[-1]
        self.lane_pi = _mlp([features_dim, *lane_arch], activation_fn)
        self.lane_vf = _mlp([features_dim, *lane_arch], activation_fn)
        self.pass_head = nn.Sequential(_mlp([2 * h, head_hidden], activation_fn), nn.Linear(head_hidden, 1))
        self.keep_head = nn.Sequential(_mlp([2 * h, head_hidden], activation_fn), nn.Linear(head_hidden, 1))
        self.vf_head = _mlp([2 * h, head_hidden], activation_fn)
        self.latent_dim_pi = 3
        self.latent_dim_vf = head_hidden

    def _lanes(self, obs):
        fr = obs.reshape(obs.shape[0], self.window, N_FEATURES)
        return fr[:, :, self.view[0]].reshape(obs.shape[0], -1), fr[:, :, self.view[1]].reshape(obs.shape[0], -1)

    @staticmethod
    def _sym(z1, z2):
        return torch.cat([z1 + z2, (z1 - z2) ** 2], dim=1)

    def forward_actor(self, obs):
        v1, v2 = self._lanes(obs)
        z1, z2 = self.lane_pi(v1), self.lane_pi(v2)
        p1 = self.pass_head(torch.cat([z1, z2], dim=1))
        p2 = self.pass_head(torch.cat([z2, z1], dim=1))
        keep = self.keep_head(self._sym(z1, z2))
        return torch.cat([keep, p1, p2], dim=1)

    def forward_critic(self, obs):
        v1, v2 = self._lanes(obs)
        return self.vf_head(self._sym(self.lane_vf(v1), self.lane_vf(v2)))

    def forward(self, obs):
        return self.forward_actor(obs), self.forward_critic(obs)

    def shrink_output_layers(self, gain: float = 0.01):
        for head in (self.pass_head, self.keep_head):
            nn.init.orthogonal_(head[-1].weight, gain=gain)
            nn.init.zeros_(head[-1].bias)

    def set_keep_probability(self, p: float):
        with torch.no_grad():
            self.keep_head[-1].bias.fill_(math.log(p))
            self.pass_head[-1].bias.fill_(math.log((1 - p) / 2))


class LaneSymmetricPolicy(ActorCriticPolicy):
    """PPO policy with the lane symmetry built in (module docstring). policy_kwargs: ``lane_arch``
    (the shared lane network, default [64, 64]), ``head_hidden`` (64), ``activation_fn``."""

    def __init__(self, observation_space, action_space, lr_schedule, lane_arch=(64, 64), head_hidden: int = 64,
                 activation_fn=nn.Tanh, **kwargs):
        self.lane_arch, self.head_hidden = list(lane_arch), int(head_hidden)
        super().__init__(observation_space, action_space, lr_schedule, activation_fn=activation_fn, **kwargs)

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = LaneSymmetricExtractor(self.features_dim, self.lane_arch, self.head_hidden,
                                                    self.activation_fn)

    def _build(self, lr_schedule) -> None:
        super()._build(lr_schedule)
        self.action_net = nn.Identity()  # the extractor's actor output already is the logits
        self.mlp_extractor.shrink_output_layers()
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)

    def _get_constructor_parameters(self) -> dict:
        data = super()._get_constructor_parameters()
        data.update(lane_arch=self.lane_arch, head_hidden=self.head_hidden)
        return data

    def set_keep_probability(self, p: float) -> None:
        self.mlp_extractor.set_keep_probability(p)


CUSTOM_POLICIES = {"LaneSymmetricPolicy": LaneSymmetricPolicy}
