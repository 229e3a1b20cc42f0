"""Looking around where the image-goal policy stands still (with the learned goal-view check).

At the goal of an ImageNav episode the policy often turns back and forth facing away from where the goal image
looks, and never stops: on the README's 200 episodes 12 of the 21 that ran to the step limit passed within
0.55 m of the goal, and the check, shown views facing the wrong way, rightly never called them near. When the
agent has stood within `STANDSTILL_M` for `look_after` decisions in image-goal mode, it turns a full circle
once there, the check looking at every view; a view it puts at `look_threshold` or above ends the episode
(success needs the place, not the heading).
"""

from __future__ import annotations

import math
from collections import deque

STANDSTILL_M = 0.6  # metres the last `look_after` image-goal decisions stayed within (of the first of them)
LOOKED_M = 1.0  # no second look this close to an earlier one


class LookAround:
    """One episode's looks. `update` is called at every image-goal decision with the check's probability of
    that decision's view."""

    def __init__(self, after: int, threshold: float, circle_turns: int) -> None:
        self.threshold = threshold
        self.circle_turns = circle_turns  # decided turns of a full circle
        self.recent: deque = deque(maxlen=after)  # map (x, z) of the last image-goal decisions
        self.looked: list[tuple[float, float]] = []  # where each look was made
        self.turns_left = 0
        self.best = 0.0

    def update(self, position: tuple[float, float], probability: float) -> str | None:
        """"turn" (look on: turn left), "stop" (a view of the look the check called the goal's) or None."""
        if self.turns_left:
            self.best = max(self.best, probability)
            self.turns_left -= 1
            if self.turns_left:
                return "turn"
            self.recent.clear()
            return "stop" if self.best >= self.threshold else None
        self.recent.append(tuple(position))
        still = len(self.recent) == self.recent.maxlen and \
            all(math.dist(p, self.recent[0]) <= STANDSTILL_M for p in self.recent)
        if not still or any(math.dist(position, q) < LOOKED_M for q in self.looked):
            return None
        self.looked.append(tuple(position))
        self.turns_left, self.best = self.circle_turns, probability
        return "turn"
