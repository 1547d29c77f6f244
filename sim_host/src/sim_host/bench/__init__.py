"""Benchmark modes of the sim host and a stand-in controller in Python."""
