"""Throughput benchmarks behind `skillswitch bench`."""
