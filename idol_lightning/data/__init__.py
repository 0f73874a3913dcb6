"""Data layer: the canonical trajectory, readers (IDOL, BROAD), the simulator, windows, DataModule."""
