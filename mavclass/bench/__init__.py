"""Benchmarks behind ``mavclass bench``."""
