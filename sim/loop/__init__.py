"""The loop: the lockstep co-simulation, the launch, the truth trace, gait metrics, the run report."""
