"""Top-down picture of one episode: the scene, the SMG (nodes, edges, blocked edges), the first node plan,
inserted obstacles, the true and the believed trajectory, where the agent first aimed each hop to a recognised
goal (object or view), where it started each detour, the places the goal-view check rejected on arrival, start
and goal."""

from __future__ import annotations

import cv2
import numpy as np

from mgnav.viz.canvas import BLOCKED, DETOUR, GOAL, HOP, OBSTACLE, PLAN, REJECTED, START, TRAJECTORY, Canvas, save_png
from mgnav.viz.graph_picture import draw_graph, graph_canvas


def episode_image(record: dict, memory=None, scene=None) -> np.ndarray:
    traj = np.asarray(record["trajectory"], dtype=np.float64)
    goals = np.asarray(record.get("goal_points") or [], dtype=np.float64).reshape(-1, 2)
    hops = np.asarray([h[:2] for h in record.get("approaches") or []], dtype=np.float64).reshape(-1, 2)
    rejected = np.asarray([r[:2] for r in record.get("rejected") or []], dtype=np.float64).reshape(-1, 2)
    canvas = graph_canvas(memory, scene) if (memory is not None or scene is not None) else \
        Canvas.around(np.concatenate([traj, goals, hops, rejected]))
    for x0, z0, x1, z1 in record.get("obstacles", []):
        a, b = canvas.px([[x0, z0], [x1, z1]])
        cv2.rectangle(canvas.image, tuple(int(v) for v in a), tuple(int(v) for v in b), OBSTACLE, -1)
    if memory is not None:
        blocked = {tuple(sorted(e)) for e in record.get("blocked_edges", [])}
        draw_graph(canvas, memory.graph, regions=False, blocked=blocked)
        path = record.get("node_path") or []
        if len(path) >= 2:
            canvas.polyline(np.asarray(memory.graph.positions)[path][:, [0, 2]], PLAN, 3)
    est = np.asarray(record.get("estimated_trajectory") or [], dtype=np.float64).reshape(-1, 2)
    if len(est) >= 2:
        canvas.polyline(est, (150, 150, 150), 1)
    canvas.polyline(traj, TRAJECTORY, 2)
    canvas.dots(traj[:1], START, 6)
    canvas.dots(hops, HOP, 6, filled=False)
    canvas.dots(np.asarray([d[:2] for d in record.get("detours") or []], dtype=np.float64).reshape(-1, 2), DETOUR, 5,
                filled=False)
    canvas.markers(rejected, REJECTED, 6, cv2.MARKER_TILTED_CROSS)
    if len(goals) > 3:  # InstanceImageNav: every view point of the goal object counts
        canvas.dots(goals, GOAL, 2)
    elif len(goals):
        canvas.markers(goals, GOAL, 9)
    verdict = "success" if record.get("success") else "failure"
    canvas.label(f"{record['scene_id']} episode {record['episode_id']}: {verdict}, SPL {100 * record.get('spl', 0):.0f}",
                 (6, 12))
    canvas.legend([
        ("trajectory", TRAJECTORY), ("believed trajectory", (150, 150, 150)), ("node plan", PLAN),
        ("blocked edge", BLOCKED), ("start", START), ("goal (view points)", GOAL), ("hop aimed at", HOP),
        ("detour started", DETOUR), ("rejected on arrival", REJECTED), ("inserted obstacle", OBSTACLE),
    ])
    return canvas.image


def write_episode_picture(path, record: dict, memory=None, scene=None) -> None:
    save_png(path, episode_image(record, memory, scene))
