"""The hook between a `WorldProfile` and `NavEnv`: one episode's noisy motion, noisy frames and odometry.

`NavEnv` calls, and only calls, `episode_effects(profile, world, rng, start)` at reset and then the object's four
methods where it moves the agent (`step`), renders its view (`observe`) and the goal view (`goal`), and reads its
GPS and compass (`pose`). The default profile gets `NO_EFFECTS`, whose methods hand everything through untouched
and draw no random number, so the clean world stays bit-identical. Frames are changed after rendering, so the
hook does not depend on the renderer.
"""

from __future__ import annotations

import math

import numpy as np

from mgnav.sim.profile import WorldProfile
from mgnav.sim.sensors import PoseSensors
from mgnav.sim.world import MOVE_FORWARD, TURN_LEFT, TURN_RIGHT, AgentState, World


class NoEffects:
    """The clean world."""

    def step(self, world: World, state: AgentState, action: int) -> tuple[AgentState, bool]:
        return world.step_action(state, action)

    def observe(self, view: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return view

    def goal(self, view: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return view

    def pose(self, state: AgentState, sensors: PoseSensors) -> dict[str, np.ndarray]:
        return sensors.read(state)


NO_EFFECTS = NoEffects()


def episode_effects(profile: WorldProfile, world: World, rng: np.random.Generator, start: AgentState) -> NoEffects:
    """The effects of one episode; draws its seed from `rng` (the env's, seeded by the episode seed) only when
    the profile changes episodes."""
    if not profile.changes_episodes:
        return NO_EFFECTS
    return EpisodeEffects(profile, world, int(rng.integers(2**63)), start)


class EpisodeEffects(NoEffects):
    def __init__(self, profile: WorldProfile, world: World, seed: int, start: AgentState) -> None:
        self.profile = profile
        # one stream per element, so turning one off never changes another's draws
        act, depth, rgb, light = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(4))
        self._act_rng, self._depth_rng, self._rgb_rng = act, depth, rgb
        self.lighting = (profile.lighting.draw(light, len(world.instance_categories))
                         if profile.lighting.enabled else None)
        self.clip = world.camera.max_depth
        self.belief = start.copy()  # the commanded-motion odometry's pose

    # ---- motion ------------------------------------------------------------------------------------------------

    def step(self, world: World, state: AgentState, action: int) -> tuple[AgentState, bool]:
        a = action if isinstance(action, (int, np.integer)) and not isinstance(action, bool) else None
        if a not in (MOVE_FORWARD, TURN_LEFT, TURN_RIGHT):
            return world.step_action(state, action)  # stop, and the world's own check of bad actions
        step, turn = world.agent.forward_step, world.agent.turn_angle
        forward = step if a == MOVE_FORWARD else 0.0
        turned = 0.0 if a == MOVE_FORWARD else (turn if a == TURN_LEFT else -turn)
        noise = self.profile.actuation
        if noise.enabled:
            along, right, dyaw = noise.sample(self._act_rng, forward, turned)
        else:
            along, right, dyaw = forward, 0.0, turned
        yaw = state.yaw
        fwd = np.array([-math.sin(yaw), 0.0, -math.cos(yaw)])
        rgt = np.array([math.cos(yaw), 0.0, -math.sin(yaw)])
        motion = fwd * along + rgt * right
        if np.any(motion):
            # the world's own collision response (sliding), so noisy moves collide as commanded ones do
            new, collided = world._move(state, motion, yaw + dyaw)
        else:
            new, collided = AgentState(state.position.copy(), yaw + dyaw), False
        self._update_belief(forward, turned, float(np.linalg.norm(motion)),
                            float(np.linalg.norm((new.position - state.position)[[0, 2]])))
        return new, collided

    def _update_belief(self, forward: float, turned: float, intended: float, covered: float) -> None:
        b = self.belief
        if forward:
            # wheel odometry: the commanded heading, the distance the wheels turned (short when blocked)
            share = min(1.0, covered / intended) if intended > 0 else 0.0
            b = AgentState(b.position + b.forward * forward * share, b.yaw)
        else:
            b = AgentState(b.position.copy(), b.yaw + turned)
        self.belief = b

    def pose(self, state: AgentState, sensors: PoseSensors) -> dict[str, np.ndarray]:
        return sensors.read(self.belief if self.profile.odometry == "commanded" else state)

    # ---- frames ------------------------------------------------------------------------------------------------

    def _rgb(self, view: dict[str, np.ndarray]) -> np.ndarray:
        rgb = view["rgb"]
        if self.lighting is not None:
            rgb = self.lighting.apply(rgb, view.get("instance"))
        if self.profile.rgb.enabled:
            rgb = self.profile.rgb.apply(rgb, self._rgb_rng)
        return rgb

    def observe(self, view: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        out = dict(view)
        out["rgb"] = self._rgb(view)
        if self.profile.depth.enabled and "depth" in view:
            out["depth"] = self.profile.depth.apply(view["depth"], self._depth_rng, clip=self.clip)
        return out

    def goal(self, view: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The goal image is taken in the episode's conditions (its light and paint), like the agent's views."""
        return {**view, "rgb": self._rgb(view)}
