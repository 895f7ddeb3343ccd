"""The finite element engine: the Q1/P0 (F-bar) element, assembly, the problem, Newton with
the consistent tangent and quasi-static steps through a load history."""
