"""Trajectories: the simulator, the synthetic Dataset file, the ETH/UCY reader and its download.
Imports world and the bottom modules (errors, files, version)."""
