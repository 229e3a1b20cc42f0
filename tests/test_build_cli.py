"""`mgnav build` from a built-in tour and from the same tour exported as posed images (TUM and COLMAP), then
`mgnav localize` of a tour frame on the result."""

import json

import cv2
import numpy as np
import pytest

from mgnav.cli import main
from mgnav.posed_images import write_posed_images
from mgnav.sim import World, generate_scene, record_tour


@pytest.fixture(scope="module")
def tour(tmp_path_factory):
    root = tmp_path_factory.mktemp("build")
    world = World(generate_scene(1003), resolution=64)
    t = record_tour(world, root / "tour", progress=False)
    world.close()
    return root, t


@pytest.mark.slow
def test_build_from_tour_and_localize(tour, capsys):
    root, t = tour
    out = root / "graph"
    assert main(["build", "--tour", str(root / "tour"), "--encoder", "classical", "--out", str(out),
                 "--cache", str(root / "cache")]) == 0
    assert (out / "graph.smg").exists() and (out / "graph.png").exists()
    assert "nodes" in capsys.readouterr().out
    query = root / "q.png"
    cv2.imwrite(str(query), cv2.cvtColor(t.rgb(0), cv2.COLOR_RGB2BGR))
    assert main(["localize", "--graph", str(out), "--image", str(query), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert np.linalg.norm(np.array(result["position"]) - t.positions[0]) < 1.5


@pytest.mark.slow
@pytest.mark.parametrize("pose_file", ["poses.txt", "images.txt"])
def test_build_from_posed_images(tour, pose_file, capsys):
    root, t = tour
    export = root / f"export-{pose_file}"
    write_posed_images(export, [t.rgb(i) for i in range(len(t))], t.positions, t.rotations)
    out = root / f"graph-{pose_file}"
    assert main(["build", "--images", str(export / "images"), "--poses", str(export / pose_file),
                 "--encoder", "classical", "--out", str(out), "--cache", str(root / "cache")]) == 0
    assert (out / "graph.smg").exists()
    capsys.readouterr()


def test_build_bad_input_is_one_line(tour, tmp_path, capsys):
    root, _ = tour
    assert main(["build", "--images", str(tmp_path), "--out", str(tmp_path / "g")]) == 2
    assert "--images needs --poses" in capsys.readouterr().err
    (tmp_path / "p.txt").write_text("a b c\n")
    assert main(["build", "--images", str(tmp_path), "--poses", str(tmp_path / "p.txt"), "--out", str(tmp_path / "g")]) == 2
    assert "expected 8 fields" in capsys.readouterr().err
    assert not (tmp_path / "g").exists(), "no partial output on bad input"


def test_localize_refuses_a_graph_of_another_encoder(tour, capsys):
    root, t = tour
    out = root / "graph"
    if not (out / "graph.smg").exists():
        assert main(["build", "--tour", str(root / "tour"), "--encoder", "classical", "--out", str(out),
                     "--cache", str(root / "cache")]) == 0
    query = root / "q2.png"
    cv2.imwrite(str(query), cv2.cvtColor(t.rgb(1), cv2.COLOR_RGB2BGR))
    assert main(["localize", "--graph", str(out), "--image", str(query), "--encoder", "random-compact"]) == 2
    assert "was built with encoder" in capsys.readouterr().err
