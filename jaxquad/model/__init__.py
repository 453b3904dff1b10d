"""The equations: plant (1), reference, disturbances, the position and attitude loops with
their observers, auxiliary systems, sliding surfaces, adaptive laws and saturations, the
command filter, the closed loop as one ODE, the parameter pytree, presets and input checks."""
