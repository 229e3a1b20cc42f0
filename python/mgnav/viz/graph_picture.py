"""A built graph on its scene: nodes with their regions, edges (blocked ones in red), keyframe cameras."""

from __future__ import annotations

import numpy as np

from mgnav.viz.canvas import BLOCKED, EDGE, NODE, Canvas, save_png


def draw_graph(canvas: Canvas, graph, regions: bool = True, blocked: set[tuple[int, int]] | None = None) -> None:
    p = np.asarray(graph.positions)[:, [0, 2]]
    edges = np.asarray(graph.edges).reshape(-1, 2)
    blocked = blocked if blocked is not None else {tuple(sorted(e)) for e in graph.blocked_edges}
    free = [e for e in edges if tuple(sorted(map(int, e))) not in blocked]
    shut = [e for e in edges if tuple(sorted(map(int, e))) in blocked]
    if free:
        canvas.segments(p[[a for a, _ in free]], p[[b for _, b in free]], EDGE, 2)
    if shut:
        canvas.segments(p[[a for a, _ in shut]], p[[b for _, b in shut]], BLOCKED, 2)
    if regions:
        canvas.circles(p, graph.config.radius, (170, 190, 240))
    canvas.dots(p, NODE, 4)


def graph_canvas(memory, scene=None, scale: float = 40.0) -> Canvas:
    """A canvas framing the graph; on the scene's top-down map when the scene is known."""
    if scene is not None:
        from mgnav.sim.topdown import map_frame, topdown_map

        frame = map_frame(scene, scale)
        return Canvas(topdown_map(scene, pixels_per_metre=scale), frame.x0, frame.z0, scale)
    return Canvas.around(np.asarray(memory.graph.positions)[:, [0, 2]], scale=scale)


def write_graph_picture(memory, path, scene=None) -> None:
    canvas = graph_canvas(memory, scene)
    draw_graph(canvas, memory.graph)
    kf = np.asarray(memory.keyframe_poses)
    if len(kf):
        # Keyframe cameras as short view rays, so one sees which way each memory looks.
        tips = kf[:, :2] + 0.3 * np.c_[-np.sin(kf[:, 2]), -np.cos(kf[:, 2])]
        canvas.segments(kf[:, :2], tips, (60, 60, 60), 1)
    g = memory.graph
    canvas.legend([(f"{g.num_nodes} nodes (d={g.config.spacing:g} m, r={g.config.radius:g} m)", NODE),
                   (f"{len(g.edges)} edges", EDGE), ("keyframe views", (60, 60, 60))])
    save_png(path, canvas.image)
