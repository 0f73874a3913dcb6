# Lightning DDP: several GPUs or nodes; also runs on CPU (accelerator=cpu devices=2, gloo backend).
defaults:
  - default
strategy: ddp
accelerator: auto
devices: 2
num_nodes: 1
sync_batchnorm: false
