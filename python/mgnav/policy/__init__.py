"""The local policy: a NavDP-style diffusion policy with a critic, a goal-match stop head and the VGGT-style
geometry adapter (paper 3.4). Users call `load_policy()`; see docs/interfaces.md for the contract."""

from __future__ import annotations

from mgnav.policy.navdp import NavDPNetwork, PolicyConfig
from mgnav.policy.navpolicy import NavPolicy, PolicyStep, load_network, load_policy, save_checkpoint
from mgnav.policy.tracking import waypoints_to_action, waypoints_to_velocity

__all__ = [
    "NavDPNetwork",
    "NavPolicy",
    "PolicyConfig",
    "PolicyStep",
    "load_network",
    "load_policy",
    "save_checkpoint",
    "waypoints_to_action",
    "waypoints_to_velocity",
]
