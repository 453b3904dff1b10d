"""File I/O kept apart from the pure core: TOML reading, gains and disturbance files, and a
run's metrics, trajectory and figures on disk."""
