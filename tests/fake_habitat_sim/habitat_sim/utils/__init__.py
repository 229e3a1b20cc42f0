from habitat_sim.utils import common  # noqa: F401
