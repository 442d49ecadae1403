"""Tests of the generator (offline symbolic derivation)."""
