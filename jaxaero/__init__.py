"""jaxaero: differentiable bridge-deck aerodynamics."""
