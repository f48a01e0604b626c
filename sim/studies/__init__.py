"""The studies built on the loop: sweeps, stability, dissipation, impacts, and their worker pool."""
