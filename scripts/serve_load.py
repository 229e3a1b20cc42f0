"""Load tests of `mgnav serve` on loopback, bounded in count and time; the figures of docs/serve.md.

    python scripts/serve_load.py latency --robots 1,2,4 --steps 60     # p50 / p99 beside the in-process agent
    python scripts/serve_load.py soak --robots 4 --minutes 10          # nothing lost, nothing misrouted, RSS flat
    python scripts/serve_load.py probes                                # the bad-input table

The server is the real command (`mgnav serve`, a child process, so its memory is measured alone) on the cached
memory of built-in scene 1000; each robot is a thread with its own built-in world, driving ImageNav episodes
through `mgnav.client`. Every answer is checked: its session id, its step number and the echoed request id.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

SCENE = 1000


def _worker(task: str, max_steps: int, episodes: int):
    from mgnav.eval.config import EvalConfig
    from mgnav.eval.worker import EpisodeWorker

    cache = Path(os.environ.get("MGNAV_CACHE", Path.home() / ".cache" / "mgnav"))
    worker = EpisodeWorker(EvalConfig(task=task, episodes=episodes, scene_seeds=(SCENE,), max_steps=max_steps), cache)
    worker.prepare(SCENE)
    return worker


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class ServerProcess:
    def __init__(self, memory: Path, workers: int, max_sessions: int, token: str | None = None) -> None:
        self.port = _free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        cmd = [sys.executable, "-X", "faulthandler", "-c", "from mgnav.cli import main; raise SystemExit(main())", "serve",
               "--memory", str(memory), "--port", str(self.port), "--workers", str(workers),
               "--max-sessions", str(max_sessions), "--log-level", "warning"]
        if token:
            cmd += ["--token", token]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL)
        from mgnav.client import NavClient

        deadline = time.monotonic() + 300
        with NavClient(self.url, token=token) as client:
            while True:
                try:
                    client.health()
                    break
                except Exception:
                    if self.proc.poll() is not None or time.monotonic() > deadline:
                        raise SystemExit("the server did not start")
                    time.sleep(0.5)

    def rss_mb(self) -> float:
        for line in Path(f"/proc/{self.proc.pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
        return float("nan")

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()


def _pct(values, q):
    return float(np.percentile(np.asarray(values, dtype=np.float64), q)) if len(values) else float("nan")


class Robot(threading.Thread):
    """Drives episodes of its own world through the server until `steps` steps or `until` (monotonic) pass."""

    def __init__(self, rid: int, url: str, worker, episodes: list[int], steps: int | None, until: float | None,
                 token: str | None = None) -> None:
        super().__init__(name=f"robot-{rid}", daemon=True)
        self.rid, self.url, self.worker, self.episodes = rid, url, worker, episodes
        self.steps, self.until, self.token = steps, until, token
        self.round_trip, self.agent_ms, self.server_ms, self.encode_ms = [], [], [], []
        self.sent = self.answered = self.misrouted = self.sessions = 0
        self.errors: list[str] = []
        self.hold_session = False  # leave the last session open (for the screenshot)

    def _done(self, taken: int) -> bool:
        if len(self.errors) >= 20:  # something is wrong: stop rather than hammer the server
            return True
        if self.steps is not None and taken >= self.steps:
            return True
        return self.until is not None and time.monotonic() >= self.until

    def run(self) -> None:
        from mgnav.client import NavClient, encode_depth, encode_npy, encode_png
        from mgnav.eval.episode import episode_seed
        from mgnav.sim import NavEnv, World, generate_scene

        c = self.worker.config
        world = World(generate_scene(SCENE), resolution=c.resolution)
        env = NavEnv(task=c.task, scene_seeds=(SCENE,), resolution=c.resolution, max_steps=c.max_steps)
        episodes = self.worker.scene(SCENE).episodes
        taken, k = 0, 0
        with NavClient(self.url, token=self.token) as client:
            while not self._done(taken):
                index = self.episodes[k % len(self.episodes)]
                k += 1
                obs, _ = env.reset(seed=episode_seed(c.seed, SCENE, index),
                                   options={"episode": episodes[index], "world": world})
                try:
                    sid = client.create_session(obs[env.goal_key], task=c.task,
                                                goal_instance=obs["goal_instance"])["session_id"]
                except Exception as exc:  # noqa: BLE001  (counted and reported, the soak goes on)
                    self.errors.append(f"create: {exc}")
                    time.sleep(1)
                    continue
                self.sessions += 1
                n, done = 0, False
                while not done and not self._done(taken):
                    t0 = time.perf_counter()
                    rgb, depth = encode_png(obs["rgb"]), encode_depth(obs["depth"])
                    inst = encode_npy(obs["instance"].astype(np.int32))
                    t1 = time.perf_counter()
                    rid = f"{self.rid}-{self.sessions}-{n}"
                    self.sent += 1
                    try:
                        answer = client.step(sid, rgb, depth, gps=obs["gps"], compass=obs["compass"], instance=inst,
                                             request_id=rid)
                    except Exception as exc:  # noqa: BLE001
                        self.errors.append(f"step {rid}: {exc}")
                        break
                    t2 = time.perf_counter()
                    n += 1
                    taken += 1
                    self.answered += 1
                    if answer["session_id"] != sid or answer["step"] != n or answer["request_id"] != rid:
                        self.misrouted += 1
                    self.encode_ms.append((t1 - t0) * 1e3)
                    self.round_trip.append((t2 - t1) * 1e3)
                    self.agent_ms.append(answer["timing_ms"]["agent"])
                    self.server_ms.append(answer["timing_ms"]["server"])
                    obs, _, term, trunc, _ = env.step(answer["action"])
                    done = term or trunc
                if self.hold_session and self._done(taken):
                    break
                try:
                    client.delete(sid)
                except Exception as exc:  # noqa: BLE001
                    self.errors.append(f"delete: {exc}")
        world.close()


def in_process(worker, episodes: list[int], steps: int) -> list[float]:
    """The in-process agent's act() time (ms) per step on the same episodes, as the evaluation runs it."""
    from mgnav.eval.episode import episode_seed, make_agent
    from mgnav.sim import NavEnv

    c, scene = worker.config, worker.scene(SCENE)
    env = NavEnv(task=c.task, scene_seeds=(SCENE,), resolution=c.resolution, max_steps=c.max_steps)
    times: list[float] = []
    k = 0
    while len(times) < steps:
        index = episodes[k % len(episodes)]
        k += 1
        obs, _ = env.reset(seed=episode_seed(c.seed, SCENE, index),
                           options={"episode": scene.episodes[index], "world": scene.world})
        agent = make_agent(c, scene, worker)  # as the evaluation builds it
        agent.reset(obs[env.goal_key], goal_instances=obs["goal_instance"])
        done = False
        while not done and len(times) < steps:
            t0 = time.perf_counter()
            action = agent.act(obs)
            times.append((time.perf_counter() - t0) * 1e3)
            obs, _, term, trunc, _ = env.step(action)
            done = term or trunc
    scene.world.clear_obstacles()
    return times


def _load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"{one:.2f} {five:.2f} {fifteen:.2f} on {os.cpu_count()} cores"


def cmd_latency(args) -> dict:
    worker = _worker(args.task, args.max_steps, 8)
    episodes = list(range(8))
    counts = [int(v) for v in args.robots.split(",")]
    out = {"load_before": _load(), "task": args.task, "max_steps": args.max_steps, "rows": []}
    local = in_process(worker, episodes, args.steps)
    out["in_process_ms"] = {"p50": _pct(local, 50), "p99": _pct(local, 99), "steps": len(local)}
    server = ServerProcess(worker.scene(SCENE).memory_dir, args.workers, max(8, max(counts)))
    try:
        for count in counts:
            robots = [Robot(i, server.url, worker, episodes[i::count] or episodes, args.steps, None)
                      for i in range(count)]
            t0 = time.monotonic()
            for r in robots:
                r.start()
            for r in robots:
                r.join()
            rt = [v for r in robots for v in r.round_trip]
            agent = [v for r in robots for v in r.agent_ms]
            over = [a - b for r in robots for a, b in zip(r.round_trip, r.agent_ms)]
            row = {"robots": count, "steps": len(rt), "wall_s": round(time.monotonic() - t0, 1),
                   "round_trip_p50": _pct(rt, 50), "round_trip_p99": _pct(rt, 99),
                   "agent_p50": _pct(agent, 50), "agent_p99": _pct(agent, 99),
                   "added_p50": _pct(over, 50), "added_p99": _pct(over, 99),
                   "encode_p50": _pct([v for r in robots for v in r.encode_ms], 50),
                   "handler_p50": _pct([a - b for r in robots for a, b in zip(r.server_ms, r.agent_ms)], 50),
                   "errors": sum(len(r.errors) for r in robots), "misrouted": sum(r.misrouted for r in robots),
                   "load": _load()}
            out["rows"].append(row)
            print(json.dumps(row), flush=True)
    finally:
        server.stop()
    out["load_after"] = _load()
    return out


def cmd_soak(args) -> dict:
    worker = _worker(args.task, args.max_steps, 8)
    server = ServerProcess(worker.scene(SCENE).memory_dir, args.workers, max(8, args.robots))
    rss: list[tuple[float, float]] = []
    start = time.monotonic()
    until = start + args.minutes * 60
    robots = [Robot(i, server.url, worker, list(range(i, 8, args.robots)) or [0], None, until)
              for i in range(args.robots)]
    try:
        for r in robots:
            r.start()
        while any(r.is_alive() for r in robots):
            rss.append((round(time.monotonic() - start, 1), round(server.rss_mb(), 1)))
            time.sleep(args.sample_s)
        for r in robots:
            r.join()
        alive = server.proc.poll() is None
    finally:
        server.stop()
    after_first = [m for t, m in rss if t >= 60]
    out = {"minutes": args.minutes, "robots": args.robots, "task": args.task, "max_steps": args.max_steps,
           "sent": sum(r.sent for r in robots), "answered": sum(r.answered for r in robots),
           "misrouted": sum(r.misrouted for r in robots), "sessions": sum(r.sessions for r in robots),
           "errors": [e for r in robots for e in r.errors][:20], "server_alive_at_end": alive,
           "steps_per_robot": [r.answered for r in robots],
           "round_trip_p50": _pct([v for r in robots for v in r.round_trip], 50),
           "round_trip_p99": _pct([v for r in robots for v in r.round_trip], 99),
           "rss_mb_at_1min": after_first[0] if after_first else None, "rss_mb_end": rss[-1][1] if rss else None,
           "rss_mb_max_after_1min": max(after_first) if after_first else None, "rss_samples": rss,
           "load_end": _load()}
    return out


def cmd_probes(args) -> dict:
    from mgnav.serve.probes import run_probes

    worker = _worker(args.task, args.max_steps, 1)
    token = "probe-token-123"
    server = ServerProcess(worker.scene(SCENE).memory_dir, 1, 4, token=token)
    try:
        results = run_probes(server.url, token=token)
    finally:
        server.stop()
    lines = ["| # | bad input | answer | field | detail |", "|---|---|---|---|---|"]
    for i, r in enumerate(results, 1):
        detail = str(r.answer.get("detail", r.answer.get("action_name", "")))[:110].replace("|", "/")
        lines.append(f"| {i} | {r.probe.name} | {r.status} | {r.answer.get('field') or '-'} | {detail} |")
    print("\n".join(lines))
    return {"probes": len(results), "passed": sum(r.passed for r in results),
            "failed": [r.probe.name for r in results if not r.passed], "table": lines}


def cmd_screenshot(args) -> dict:
    """One robot drives an episode through the server while headless chromium shows its live page; the page is
    saved after `--steps` steps (docs/images/serve.png)."""
    import shutil

    from selenium import webdriver
    from selenium.webdriver.support.ui import WebDriverWait

    worker = _worker(args.task, args.max_steps, 8)
    server = ServerProcess(worker.scene(SCENE).memory_dir, args.workers, 4)
    options = webdriver.ChromeOptions()
    options.binary_location = shutil.which("chromium")
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--window-size=1000,1040"):
        options.add_argument(arg)
    browser = webdriver.Chrome(options=options, service=webdriver.ChromeService(shutil.which("chromedriver")))
    try:
        robot = Robot(0, server.url, worker, [args.episode], args.steps, None)
        robot.hold_session = True
        browser.get(server.url + "/")
        robot.start()
        robot.join()
        WebDriverWait(browser, 30).until(
            lambda b: b.find_element("id", "map").get_attribute("data-step") == str(robot.answered))
        time.sleep(1.0)  # the frame image loads after the event
        Path(args.image).parent.mkdir(parents=True, exist_ok=True)
        browser.save_screenshot(args.image)
    finally:
        browser.quit()
        server.stop()
    return {"image": args.image, "steps": robot.answered}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("what", choices=["latency", "soak", "probes", "screenshot"])
    p.add_argument("--robots", default="1,2,4", help="latency: robot counts; soak: one count")
    p.add_argument("--steps", type=int, default=60, help="latency: steps per robot (and of the in-process run)")
    p.add_argument("--minutes", type=float, default=10.0)
    p.add_argument("--task", default="imagenav")
    p.add_argument("--max-steps", type=int, default=80, help="steps per episode (episodes cycle)")
    p.add_argument("--workers", type=int, default=2, help="the server's agent threads")
    p.add_argument("--sample-s", type=float, default=5.0, help="soak: seconds between RSS samples")
    p.add_argument("--out", help="write the figures as JSON here")
    p.add_argument("--image", default="docs/images/serve.png", help="screenshot: where the page is saved")
    p.add_argument("--episode", type=int, default=0, help="screenshot: which episode the robot drives")
    args = p.parse_args()
    if args.what == "soak":
        args.robots = int(str(args.robots).split(",")[-1])
    out = {"latency": cmd_latency, "soak": cmd_soak, "probes": cmd_probes, "screenshot": cmd_screenshot}[args.what](args)
    if args.out:
        Path(args.out).write_text(json.dumps(out, indent=1))
    print(json.dumps({k: v for k, v in out.items() if k not in ("rss_samples", "table")}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
