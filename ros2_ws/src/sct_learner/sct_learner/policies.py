"""SAC policies of the learner (ROS-free)."""
from __future__ import annotations

from stable_baselines3.sac.policies import SACPolicy
from torch import nn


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
