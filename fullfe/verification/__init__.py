"""Verification benchmarks of the finite element engine (Cook's membrane, ...)."""
