"""Simulation machinery: RK4, the rollouts (metrics accumulated inside ``lax.scan``), the
batch-minor layout, the metrics of a run and the validated, compiled entry points."""
