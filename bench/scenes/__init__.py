"""Synthetic Consensus-Inversion scenes: procedural textures, box-built objects, smooth motions,
a z-buffered stereo quad renderer, the paper's scene catalogue and ``edge-bench synth``."""
