"""Episode videos: per step, the observation, the goal image and the keyframe of the node the agent is
heading to, side by side, with the mode written under them."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from mgnav.errors import InvalidInputError
from mgnav.io_utils import atomic_write


class EpisodeRecorder:
    """A `recorder(observation, agent, env)` for `EpisodeWorker.run` that collects video frames."""

    def __init__(self, goal_key: str, side: int = 160) -> None:
        self.goal_key, self.side = goal_key, side
        self.frames: list[np.ndarray] = []

    def _tile(self, image: np.ndarray | None, title: str) -> np.ndarray:
        tile = np.full((self.side + 18, self.side, 3), 255, np.uint8)
        if image is not None:
            tile[:self.side] = cv2.resize(np.asarray(image), (self.side, self.side), interpolation=cv2.INTER_NEAREST)
        cv2.putText(tile, title, (4, self.side + 13), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (0, 0, 0), 1, cv2.LINE_AA)
        return tile

    def __call__(self, observation: dict, agent, env) -> None:
        s = agent.state
        keyframe, title = None, "subgoal: -"
        if agent.memory is not None and s.path:
            node = s.path[0]
            idx = np.flatnonzero(agent.memory.graph.keyframe_node == node)
            if idx.size:
                keyframe, title = agent.memory.keyframe_images[idx[0]], f"subgoal node {node}"
        row = np.concatenate([
            self._tile(observation["rgb"], f"observation ({s.mode})"),
            self._tile(observation[self.goal_key], "goal"),
            self._tile(keyframe, title),
        ], axis=1)
        self.frames.append(row)

    def write(self, path: str | Path, fps: int = 8) -> Path:
        if not self.frames:
            raise InvalidInputError("no frames were recorded")
        import imageio.v2 as imageio

        def write(tmp: Path) -> None:
            with imageio.get_writer(tmp, format="FFMPEG", mode="I", fps=fps, codec="libx264",
                                    macro_block_size=1, output_params=["-pix_fmt", "yuv420p"]) as w:
                for f in self.frames:
                    w.append_data(f)

        return atomic_write(Path(path), write)
