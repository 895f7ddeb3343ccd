"""Tests of the full model."""
