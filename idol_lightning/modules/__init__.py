"""LightningModules: training, validation and test logic around the networks."""
