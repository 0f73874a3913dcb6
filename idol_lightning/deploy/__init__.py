"""Use a trained pipeline outside the experiments: predict on recordings without ground truth
(:mod:`~idol_lightning.deploy.predict`, ``idol-predict``) and export it for a device
(:mod:`~idol_lightning.deploy.export`, ``idol-export``). docs/own_recordings.md."""
