"""Reduced-order models of the generalized aerodynamic forces and ROM-coupled stability."""
