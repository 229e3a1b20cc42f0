"""The Ray backend feeds the same resumable results folder as the local pool, and the local Ray it starts
listens on loopback only."""

import ipaddress
import json
import os
from pathlib import Path

import pytest

from mgnav.cli import main

ray = pytest.importorskip("ray")


def _eval(root, cache, *extra):
    return main(["eval", "--task", "imagenav", "--scene-seeds", "1000", "--max-steps", "14", "--encoder", "classical",
                 "--out", str(root / "res"), "--cache", str(cache), "--no-progress", *extra])


def _descendants(pid: int) -> set[int]:
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            # the command name may hold spaces and parentheses: the fields after it follow the last ")"
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue  # the process ended meanwhile
        children.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    found, todo = {pid}, [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            if child not in found:
                found.add(child)
                todo.append(child)
    return found


def _address(hex_address: str) -> ipaddress.IPv4Address | ipaddress.IPv6Address:
    raw = bytes.fromhex(hex_address)  # /proc/net/tcp*: 32-bit words in host (little-endian) order
    raw = b"".join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))
    address = ipaddress.ip_address(raw)
    return getattr(address, "ipv4_mapped", None) or address


def listening_addresses(pids: set[int]) -> list:
    """The local addresses of the TCP sockets these processes listen on (Linux /proc)."""
    inodes = set()
    for pid in pids:
        try:
            links = [os.readlink(fd) for fd in Path(f"/proc/{pid}/fd").iterdir()]
        except OSError:
            continue
        inodes |= {link[8:-1] for link in links if link.startswith("socket:[")}
    found = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            if fields[3] == "0A" and fields[9] in inodes:  # 0A: LISTEN
                found.append(_address(fields[1].split(":")[0]))
    return found


@pytest.mark.slow
def test_ray_resumes_a_local_folder_on_a_loopback_only_ray(tmp_path, scene_cache, monkeypatch, capsys):
    assert _eval(tmp_path, scene_cache, "--episodes", "1") == 0
    seen = []
    kill = ray.kill

    def kill_and_look(actor, **kw):  # the run's last moment with every actor alive
        if not seen and Path("/proc/net/tcp").exists():
            seen.extend(listening_addresses(_descendants(os.getpid())))
        return kill(actor, **kw)

    monkeypatch.setattr(ray, "kill", kill_and_look)
    assert _eval(tmp_path, scene_cache, "--episodes", "3", "--backend", "ray", "--workers", "2") == 0
    records = [json.loads(l) for l in (tmp_path / "res" / "episodes.jsonl").read_text().splitlines()]
    assert sorted(r["episode_id"] for r in records) == ["0", "1", "2"]
    summary = json.loads((tmp_path / "res" / "summary.json").read_text())
    assert summary["episodes"] == 3 and summary["backend"] == "ray"
    assert not ray.is_initialized()  # the Ray the run started is shut down with it
    if Path("/proc/net/tcp").exists():
        # the GCS, the raylet, its agents, the driver and the actors each listen somewhere: all on loopback
        assert len(seen) >= 4, seen
        assert all(a.is_loopback for a in seen), [str(a) for a in seen]
    capsys.readouterr()


def test_an_address_that_does_not_answer_is_a_clear_error(tmp_path, capsys):
    assert _eval(tmp_path, tmp_path / "cache", "--episodes", "1", "--backend", "ray",
                 "--ray-address", "127.0.0.1:9") == 2
    assert "does not answer" in capsys.readouterr().err
