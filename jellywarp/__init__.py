"""jellywarp: a swimming jellyfish on NVIDIA Warp."""

__version__ = "0.1.0"
