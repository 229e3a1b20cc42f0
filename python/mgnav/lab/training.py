"""What the `mgnav train ...` commands share: one argument dialect, one run folder, one checkpoint layout.

Every trainer takes `--scene-seeds A-B` (training scenes, a seed range), `--out RUN_DIR`, `--resume`,
`--device`, `--seed`, `--steps`, `--data DIR`, `--threads` and `--export-to-assets`. It writes only into its run
folder (default `runs/train-<model>-<timestamp>` under the current directory), laid out as Hugging Face and
lerobot lay out a checkpoint, the same for every model:

    RUN_DIR/model.safetensors   the weights (their metadata carries the model's format and configuration)
    RUN_DIR/config.json         the model's configuration
    RUN_DIR/card.md             the command, seed, data and metrics of the run
    RUN_DIR/metrics.json        what the run measured
    RUN_DIR/train_state.pt      step, optimiser and random generators, for `--resume`
    RUN_DIR/data/               generated training data (unless `--data` puts it elsewhere, to share it)

`train_state.pt` holds tensors, numbers, strings, lists and dicts only and is read with
`torch.load(weights_only=True)`: a file that needs code to unpickle is refused, and its code never runs.
A shipped asset under `mgnav/assets/` is replaced only by `--export-to-assets` (into `$MGNAV_EXPORT_ASSETS_DIR`
when that is set, which tests use to export into a copy).
"""

from __future__ import annotations

import argparse
import math
import os
import pickle
import re
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mgnav.errors import CheckpointError, ConfigError
from mgnav.io_utils import atomic_write, atomic_write_json, atomic_write_text

TRAIN_SEEDS_MAX = 999  # docs/interfaces.md: training scenes 0..999, evaluation scenes from 1000
WEIGHTS = "model.safetensors"
CONFIG = "config.json"
CARD = "card.md"
METRICS = "metrics.json"
TRAIN_STATE = "train_state.pt"
PACKAGE_DIR = Path(__file__).resolve().parent.parent
EXPORT_ENV = "MGNAV_EXPORT_ASSETS_DIR"
LIGHTING = ("mild", "strong")  # a trainer's `--lighting`: its own jitter, or also the hard world's range of light


def add_train_arguments(parser: argparse.ArgumentParser, model: str, *, scene_seeds: str, steps: int,
                        seed: int = 0, threads: int = 1) -> None:
    """The arguments every `mgnav train MODEL` takes."""
    parser.add_argument("--scene-seeds", default=scene_seeds, metavar="A-B",
                        help=f"training scene seeds, a range A-B within 0-{TRAIN_SEEDS_MAX} (default {scene_seeds})")
    parser.add_argument("--out", type=Path, default=None, metavar="RUN_DIR",
                        help=f"run folder (default runs/train-{model}-<timestamp> under the current directory): "
                             "model.safetensors, config.json, card.md, metrics.json, train_state.pt")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out from its train_state.pt")
    parser.add_argument("--data", type=Path, default=None, metavar="DIR",
                        help="generated-data folder (default RUN_DIR/data; share one between runs to generate once)")
    parser.add_argument("--steps", type=int, default=steps, help=f"training steps (default {steps}); "
                        "with --resume, a larger value trains on")
    parser.add_argument("--seed", type=int, default=seed, help=f"random seed (default {seed})")
    parser.add_argument("--device", default="cpu", help="torch device: cpu (default), cuda, cuda:1, ...")
    parser.add_argument("--threads", type=int, default=threads,
                        help=f"torch CPU threads (default {threads}; 1 is fastest on a shared box)")
    parser.add_argument("--export-to-assets", action="store_true",
                        help=f"also replace the shipped model in mgnav/assets/{model}/ "
                             "with this run's (the only way a trainer writes there)")


def add_fine_tune_arguments(parser: argparse.ArgumentParser, weights: str, example: str, mild: str, strong: str) -> None:
    """`--lighting` (`mild`, `strong`: what each augments, in the trainer's words) and `--init` (fine-tune from
    `weights` of the same configuration, e.g. `example`), for the trainers that take them."""
    parser.add_argument("--lighting", choices=LIGHTING, default="mild",
                        help=f"photometric augmentation: mild ({mild}) or strong ({strong}; exposure 0.6-1.4, "
                             "gamma 0.8-1.25, a colour cast: the hard world's range of light; default %(default)s)")
    parser.add_argument("--init", type=Path, default=None, metavar="WEIGHTS",
                        help=f"fine-tune from these {weights} weights (e.g. {example}; the same network "
                             "configuration) instead of training from scratch")


def add_embodiment_argument(parser: argparse.ArgumentParser, model: str) -> None:
    """`--embodiment`: the robot whose camera a trainer renders its data with, as the agent hands its frames to
    `model`."""
    from mgnav.embodiment import DEFAULT

    parser.add_argument("--embodiment", default=DEFAULT.name, metavar="NAME|FILE",
                        help=f"the robot whose camera the data are rendered with, as the agent hands its frames to "
                             f"the {model} (cut to the models' field of view, at their input size): a preset or a "
                             "JSON file (default: the built-in robot, %(default)s)")


def fine_tune_signature(args: argparse.Namespace) -> dict[str, str]:
    """What `--lighting` and `--init` add to a run's resume signature: nothing at their defaults (runs written
    before them still resume), else the lighting and the initial weights' name and digest."""
    from mgnav.io_utils import file_digest

    out = {}
    if args.lighting != "mild":
        out["lighting"] = args.lighting
    if args.init is not None:
        out["init"] = f"{args.init.name}:{file_digest(args.init, 10)}"
    return out


def init_text(report: dict) -> str:
    """The card's words for a run fine-tuned from given weights (its report's "init"), or nothing."""
    return f" (fine-tuned from `{report['init']}`, itself trained here)" if report.get("init") else ""


def hard_light_draws(count: int, seed: int) -> list:
    """`count` draws of the hard world's episode light (`mgnav.sim.photometric.LightingChange`, no object to
    repaint), the same for a seed: the light held-out figures are measured under."""
    import numpy as np

    from mgnav.sim.profile import WorldProfile

    light, rng = WorldProfile.resolve("hard").lighting, np.random.default_rng([seed, 7919])
    return [light.draw(rng, 0) for _ in range(count)]


def parse_train_seeds(text: str, flag: str = "--scene-seeds") -> list[int]:
    """A seed range of training scenes (0-999): evaluation scenes are never trained on."""
    from mgnav.sim.seeds import parse_seeds

    seeds = parse_seeds(text)
    if max(seeds) > TRAIN_SEEDS_MAX:
        raise ConfigError(f"{flag} {text!r}: training scenes are seeds 0-{TRAIN_SEEDS_MAX} (evaluation scenes start "
                          f"at {TRAIN_SEEDS_MAX + 1}), got up to {max(seeds)}")
    return seeds


def parse_held_out_seeds(text: str, flag: str = "--eval-seeds") -> list[int]:
    from mgnav.sim.seeds import parse_seeds

    seeds = parse_seeds(text)
    if min(seeds) <= TRAIN_SEEDS_MAX:
        raise ConfigError(f"{flag} {text!r}: held-out evaluation scenes are seeds >= {TRAIN_SEEDS_MAX + 1}, "
                          f"got from {min(seeds)}")
    return seeds


def check_positive(args: argparse.Namespace, *names: str) -> None:
    for name in names:
        value = getattr(args, name)
        if value < 1:
            raise ConfigError(f"--{name.replace('_', '-')} must be positive, got {value}")


def warmup_cosine_lr(step: int, lr: float, warmup: int, steps: int, floor: float) -> float:
    """Linear warm-up over `warmup` steps, then a cosine decay to `floor` x `lr` at `steps`."""
    if step < warmup:
        return lr * (step + 1) / warmup
    t = (step - warmup) / max(1, steps - warmup)
    return lr * (floor + (1.0 - floor) * 0.5 * (1.0 + math.cos(math.pi * min(1.0, t))))


def resolve_device(name: str):
    import torch

    try:
        device = torch.device(name)
    except (RuntimeError, TypeError):
        raise ConfigError(f"--device {name!r}: expected cpu, cuda or cuda:N") from None
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"--device {name!r}: this torch sees no CUDA device; use --device cpu")
    if device.type not in ("cpu", "cuda"):
        raise ConfigError(f"--device {name!r}: expected cpu, cuda or cuda:N")
    return device


def command_of(args: argparse.Namespace, model: str) -> str:
    """The command line that repeats this run (every option spelled out, so defaults changed later do not
    change what it means)."""
    parts = [f"mgnav train {model}"]
    for key, value in vars(args).items():
        if key in ("func", "command_path", "command", "member") or value is None or value is False:
            continue
        flag = "--" + key.replace("_", "-")
        parts.append(flag if value is True else f"{flag} {value}")
    return " ".join(parts)


def render_missing_shards(seeds: list[int], per_shard: int, path_of: Callable[[list[int]], Path],
                          render_scene: Callable[[int], Any], combine: Callable[[list[Any]], dict[str, Any]],
                          desc: str) -> list[list[int]]:
    """Generated data in shards of `per_shard` scenes: every shard not yet at `path_of(block)` is made scene by
    scene (`render_scene(seed)`, one progress bar over the scenes), joined by `combine(parts)` and written
    atomically, so an interrupted run resumes at the shard it was on. Returns the blocks, for loading."""
    from tqdm import tqdm

    from mgnav.io_utils import atomic_write_npz

    blocks = [seeds[i : i + per_shard] for i in range(0, len(seeds), per_shard)]
    todo = [b for b in blocks if not path_of(b).is_file()]
    with tqdm(total=sum(len(b) for b in todo), desc=desc, unit="scene", disable=not todo) as bar:
        for block in todo:
            parts = []
            for seed in block:
                parts.append(render_scene(seed))
                bar.update(1)
            atomic_write_npz(path_of(block), combine(parts))
    return blocks


# --- the run folder -----------------------------------------------------------------------------------------------


@dataclass
class RunFolder:
    path: Path
    data: Path
    model: str

    @property
    def weights(self) -> Path:
        return self.path / WEIGHTS

    @property
    def state(self) -> Path:
        return self.path / TRAIN_STATE

    @classmethod
    def open(cls, args: argparse.Namespace, model: str, *, training: bool = True) -> RunFolder:
        """The run folder of `args`, created. A folder that already holds a training state is continued only
        with `--resume`; `--resume` needs one. `training=False` (data only, calibration only) skips both checks."""
        out = args.out
        if out is None:
            if args.resume:
                raise ConfigError("--resume needs --out RUN_DIR: the run folder to continue")
            out = Path("runs") / f"train-{model}-{time.strftime('%Y%m%d-%H%M%S')}"
        out = Path(out)
        if _inside(out, PACKAGE_DIR):
            raise ConfigError(f"--out {str(out)!r} lies inside the mgnav package; runs are written elsewhere "
                              "(shipped models are replaced only by --export-to-assets)")
        if training:
            has_state = (out / TRAIN_STATE).is_file()
            if args.resume and not has_state:
                raise ConfigError(f"--resume: {out} holds no {TRAIN_STATE} to continue from")
            if has_state and not args.resume:
                raise ConfigError(f"{out} already holds a run ({TRAIN_STATE}); pass --resume to continue it, "
                                  "or choose another --out")
            if args.resume:
                load_train_state(out / TRAIN_STATE)  # refused now, before any data is generated
        out.mkdir(parents=True, exist_ok=True)
        data = Path(args.data) if args.data is not None else out / "data"
        return cls(out, data, model)

    def write_results(self, metrics: dict[str, Any], card: str, config: dict[str, Any] | None = None) -> None:
        atomic_write_json(self.path / METRICS, metrics)
        atomic_write_text(self.path / CARD, card)
        if config is not None:
            atomic_write_json(self.path / CONFIG, config)

    def export_to_assets(self, files: dict[str, str]) -> Path:
        """Copies run files (run-folder name -> shipped name) into the model's asset folder, each atomically."""
        root = Path(os.environ[EXPORT_ENV]) if os.environ.get(EXPORT_ENV) else PACKAGE_DIR / "assets"
        target = root / self.model
        target.mkdir(parents=True, exist_ok=True)
        for source, name in files.items():
            atomic_write(target / name, lambda p, source=source: shutil.copyfile(self.path / source, p))
        print(f"exported {', '.join(files.values())} to {target}")
        return target


def _inside(path: Path, folder: Path) -> bool:
    try:
        path.resolve().relative_to(folder.resolve())
    except ValueError:
        return False
    return True


# --- the training state ---------------------------------------------------------------------------------------------


def save_train_state(path: Path, state: dict[str, Any]) -> None:
    """Tensors, numbers, strings, lists and dicts only (what `weights_only=True` reads), written atomically."""
    import torch

    atomic_write(path, lambda p: torch.save(state, p))


def load_train_state(path: Path, signature: dict[str, Any] | None = None) -> dict[str, Any]:
    """The state at `path`, read with `weights_only=True`; refused when it needs code to load (its code does not
    run) or when it was written by a run with another `signature`."""
    import torch

    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        found = re.search(r"(?:Unsupported global|GLOBAL|Unsupported operand)[^\n.;]*", str(exc))
        what = found.group(0).strip() if found else type(exc).__name__
        raise CheckpointError(f"refused to load training state {str(path)!r}: it is not plain data (tensors, numbers, "
                              f"lists, dicts) and would run code to unpickle ({what}); it was not loaded") from None
    except Exception as exc:  # a foreign or damaged file
        raise CheckpointError(f"cannot read training state {str(path)!r}: {exc}") from exc
    if not isinstance(state, dict):
        raise CheckpointError(f"training state {str(path)!r} holds a {type(state).__name__}, expected a dict")
    if signature is not None and state.get("signature") != signature:
        raise CheckpointError(
            f"training state {str(path)!r} belongs to another run ({state.get('signature')}); this run is "
            f"{signature}; use another --out"
        )
    return state


def save_checkpoint(path: Path, model, optimizer, step: int, elapsed_s: float, signature: dict, rng) -> None:
    """Model, optimiser, progress and both random generators (the depth and geometry trainers' state)."""
    import torch

    state = {"model": model.state_dict(), "optimizer": optimizer.state_dict(), "step": step, "elapsed_s": elapsed_s,
             "signature": signature, "numpy_rng": rng.bit_generator.state, "torch_rng": torch.get_rng_state()}
    save_train_state(path, state)


def resume(path: Path, signature: dict, model, optimizer, rng, resuming: bool) -> tuple[int, float]:
    """Loads the state at `path` into `model`, `optimizer` and `rng` when `resuming`; returns (step, elapsed
    seconds) to continue from, (0, 0.0) for a fresh start."""
    import torch

    if not resuming:
        return 0, 0.0
    state = load_train_state(path, signature)
    model.load_state_dict(state["model"])
    optimizer.load_state_dict(state["optimizer"])
    rng.bit_generator.state = state["numpy_rng"]
    torch.set_rng_state(state["torch_rng"])
    step = int(state["step"])
    print(f"resuming from step {step}")
    return step, float(state["elapsed_s"])


def relight(rng, *batches, share: float = 0.75, cast_std: float = 0.08) -> tuple:
    """`share` of the samples of float batches in [0, 1] under the hard world's range of light (its profile's
    exposure gain, log-uniform, and gamma ranges, `mgnav.sim.photometric`), with a colour cast of `cast_std` per
    channel: wider than the profile's 6 %, to stand in for the walls' repaint, which views without an instance
    buffer cannot get. Sample i of every batch gets the same draw, as a goal image and the views of its episode
    share one light. Networks trained without it read that light as something else: the depth network as
    distance (goal views placed 13 % nearer), the goal-view check as a match (docs/hard_world.md)."""
    import numpy as np
    import torch

    from mgnav.sim.profile import WorldProfile

    light, n = WorldProfile.resolve("hard").lighting, len(batches[0])
    on = torch.from_numpy(rng.random((n, 1, 1, 1)) < share)
    exposure = np.exp(rng.uniform(math.log(light.gain[0]), math.log(light.gain[1]), (n, 1, 1, 1)))
    cast = np.clip(1.0 + rng.normal(0.0, cast_std, (n, 3, 1, 1)), 0.5, 1.5)
    gamma = torch.from_numpy(rng.uniform(*light.gamma, (n, 1, 1, 1)).astype(np.float32))
    scale = torch.from_numpy((exposure * cast).astype(np.float32))
    return tuple(torch.where(on, (x * scale).clamp(0.0, 1.0) ** gamma, x) for x in batches)


def delivered_camera(embodiment: str, size: tuple[int, int]) -> str:
    """The camera of a robot's frames as the agent hands them to the shipped models (cut to their field of view,
    at `size` (H, W)), as the JSON a data generator renders with; "" for the built-in robot, whose data stays
    what it always was."""
    import json

    from mgnav.agent.frames import FramePrep
    from mgnav.embodiment import DEFAULT, Embodiment

    view = FramePrep(Embodiment.resolve(embodiment), size, DEFAULT.rgb_hfov).view
    return "" if view == DEFAULT else json.dumps(view.to_dict(), sort_keys=True)
