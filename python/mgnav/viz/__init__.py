"""Pictures of what the agent knows and did: top-down maps with the SMG, paths and trajectories; videos."""
