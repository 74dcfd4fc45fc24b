"""Warp kernels and @wp.func only: no allocation, no I/O, no imports of jellywarp."""
