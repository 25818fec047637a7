"""edge-train: learns a static/dynamic segmentation network from SLAM outliers (offline)."""
