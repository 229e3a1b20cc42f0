"""The server's settings (`mgnav serve` flags)."""

from __future__ import annotations

from dataclasses import dataclass, field

from mgnav.embodiment import Embodiment
from mgnav.errors import ConfigError
from mgnav.serve.agents import ModelConfig

LOOPBACK = ("127.0.0.1", "::1", "localhost")


@dataclass(frozen=True)
class ServeConfig:
    memories: tuple[str, ...] = ()  # memory folders (mgnav build --out); sessions pick one by its folder name
    host: str = "127.0.0.1"
    port: int = 8000
    token: str | None = None  # when set, every request needs `Authorization: Bearer TOKEN` (or ?token=TOKEN)
    max_sessions: int = 8
    idle_timeout: float = 300.0  # seconds without a request after which a session is dropped
    max_body_bytes: int = 8 << 20  # a 1280x720 PNG and a float32 depth of the same size fit well within
    max_steps: int = 5000  # per session; bounds what one session keeps (trajectory, logs)
    workers: int = 2  # threads running agent steps (each session's steps stay serialised)
    models: ModelConfig = field(default_factory=ModelConfig)
    embodiment: str | Embodiment = "mgnav"  # the robot's camera (a preset name, a JSON file or an Embodiment):
    # the frame size, field of view and depth range / units the server expects (mgnav.serve.camera)

    def __post_init__(self) -> None:
        object.__setattr__(self, "embodiment", Embodiment.resolve(self.embodiment))  # an unknown one fails here
        if not self.memories:
            raise ConfigError("--memory: at least one memory folder is needed (made by `mgnav build --out DIR`)")
        checks = {"port": (self.port, 0, 65535), "max_sessions": (self.max_sessions, 1, 10_000),
                  "max_steps": (self.max_steps, 1, 1_000_000), "workers": (self.workers, 1, 64),
                  "max_body_bytes": (self.max_body_bytes, 1024, 1 << 30), "idle_timeout": (self.idle_timeout, 1, 86_400)}
        for name, (value, low, high) in checks.items():
            if not low <= value <= high:
                raise ConfigError(f"--{name.replace('_', '-')} must be within [{low}, {high}], got {value}")
        if self.token is not None and len(self.token) < 8:
            raise ConfigError("--token must be at least 8 characters")

    @property
    def loopback(self) -> bool:
        return self.host in LOOPBACK
