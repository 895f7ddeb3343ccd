"""Tests of the reduced model."""
