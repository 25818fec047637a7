"""edge-bench: synthetic Consensus-Inversion scenes, the paper's metrics and a suite runner."""
