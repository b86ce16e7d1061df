"""SAC policies of the learner (ROS-free)."""
from __future__ import annotations

import gymnasium as gym
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.sac.policies import SACPolicy
from torch import nn


class ScaledInput(BaseFeaturesExtractor):
    """The flat observation times a fixed factor per coordinate (SacConfig.position_scale).

    The pose is in metres and radians, and a centimetre of position moves a network input by
    0.01 where one step's turn of 6 degrees moves it by 0.1; scaling the positions lets the
    first layer resolve both alike from its initial weights on.  The buffer, the logs and the
    bags keep the pose unscaled: only what the networks read changes."""

    def __init__(self, observation_space: gym.spaces.Box, scale):
        n = int(gym.spaces.utils.flatdim(observation_space))
        super().__init__(observation_space, n)
        scale = [float(x) for x in scale]
        if len(scale) != n or not all(x > 0 for x in scale):
            raise ValueError(f'ScaledInput: expected {n} positive factors, got {scale!r}')
        self.register_buffer('scale', torch.tensor(scale, dtype=torch.float32))

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return torch.flatten(observations, start_dim=1) * self.scale


class LayerNormSACPolicy(SACPolicy):
    """SB3's SAC policy whose critics normalise every hidden layer: Linear, LayerNorm, ReLU.

    A plain MLP critic fitted to a few hundred demonstrated transitions extrapolates freely to
    the actions they do not contain, and the actor, following its gradient, leaves the
    demonstrated behaviour for actions whose value nothing supports.  With LayerNorm the
    features of any input have a fixed norm, so the Q-value of an unseen action stays within
    reach of the values the buffer taught (Ball et al.'s RLPD uses it for the same reason).
    The actor is SB3's."""

    def make_critic(self, features_extractor=None):
        critic = super().make_critic(features_extractor)
        for i, q_net in enumerate(critic.q_networks):
            layers = []
            for j, layer in enumerate(q_net):
                layers.append(layer)
                if isinstance(layer, nn.Linear) and j < len(q_net) - 1:
                    layers.append(nn.LayerNorm(layer.out_features))
            normed = nn.Sequential(*layers).to(self.device)
            critic.add_module(f'qf{i}', normed)
            critic.q_networks[i] = normed
        return critic
