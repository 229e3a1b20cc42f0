"""Bring your own scene: a Scene is plain data (rooms, doors, walls, objects made of boxes and cylinders) that
both the renderer and the Rust collision world are built from. Here: a two-room flat written by hand, saved as
JSON, and set up as the built-in scenes are (`mgnav.scene_setup.prepare_scene`): toured, turned into a graph,
and one ImageNav episode generated on it.

    python examples/custom_scene.py [--tiny]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from mgnav.scene_setup import prepare_scene
from mgnav.sim import Door, Material, Room, Scene, SceneObject
from mgnav.sim.furniture import bed, sofa, plant
from mgnav.sim.layout import Rect, floor_and_ceiling, room_walls

import numpy as np


def two_room_flat() -> Scene:
    rng = np.random.default_rng(7)
    height = 2.6
    rects = [Rect(0.0, 0.0, 4.0, 4.0), Rect(4.0, 0.0, 8.0, 4.0)]
    door = Door(a=0, b=1, center=(4.0, 2.0), width=1.0, axis="z")
    wood, tiles = Material((0.75, 0.6, 0.45), "wood/0"), Material((0.85, 0.85, 0.9), "tiles/1")
    walls_m = [Material((0.9, 0.85, 0.7), "plaster/1"), Material((0.7, 0.8, 0.9), "plaster/2")]
    ceiling = Material((0.95, 0.95, 0.95), "plaster/0")
    rooms, walls, surfaces = [], [], []
    for i, (rect, kind, floor) in enumerate(zip(rects, ("living_room", "bedroom"), (wood, tiles))):
        rooms.append(Room(id=i, type=kind, bounds=rect.tuple(), floor=floor, wall=walls_m[i]))
        walls += room_walls(rect, [door], height, walls_m[i])
        surfaces += floor_and_ceiling(rect, height, floor, ceiling)
    objects = []
    for room, (make, x, z, yaw) in ((0, (sofa, 1.0, 0.6, 0.0)), (0, (plant, 3.5, 3.5, 0.0)),
                                   (1, (bed, 6.0, 0.9, 0.0)), (1, (plant, 7.5, 3.5, 0.0))):
        piece = make(rng)
        objects.append(SceneObject(len(objects), piece.category, room, (x, 0.0, z), yaw, piece.placed(x, z, yaw)))
    scene = Scene(seed=-1, bounds=(0.0, 0.0, 8.0, 4.0), wall_height=height, rooms=rooms, doors=[door], walls=walls,
                  surfaces=surfaces, objects=objects, name="two_room_flat")
    scene.validate()
    return scene


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tiny", action="store_true")
    args = parser.parse_args()
    out = Path(tempfile.mkdtemp(prefix="mgnav-scene-"))
    scene = two_room_flat()
    scene.save(out / "two_room_flat.json")
    scene = Scene.load(out / "two_room_flat.json")  # what a user with their own JSON starts from
    # Tour, graph (keyframes only: no segmenter) and one episode, cached under the scene's name and contents.
    with prepare_scene(scene, task="imagenav", episodes=1, encoder="classical" if args.tiny else "compact",
                       segmenter="none", resolution=64 if args.tiny else 128, cache=out / "cache") as prepared:
        memory, episodes = prepared.memory, prepared.episodes
        print(f"{scene.scene_id}: {len(prepared.tour)} tour frames -> {memory.graph.num_nodes} nodes, "
              f"{memory.graph.num_edges} edges; episode start {np.round(episodes[0].start_position, 2).tolist()}")


if __name__ == "__main__":
    main()
