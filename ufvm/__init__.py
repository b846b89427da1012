"""ufvm: unstructured finite-volume solver for bubbly vortical flows.

Implements the Euler-Lagrange / discrete element model of Finn, Shams & Apte (2010),
"Modeling and simulation of multiple bubble entrainment and interactions with two
dimensional vortical flows".  See docs/equations.md for where each equation lives.
"""

__version__ = "0.1.0"
