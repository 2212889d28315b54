"""Aerodynamic data of a deck: static coefficients, flutter derivatives, admittance."""
