"""Tests of the analysis, the command line and the explorer."""
