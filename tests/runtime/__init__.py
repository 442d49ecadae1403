"""Tests of the runtime package bclss_runtime."""
