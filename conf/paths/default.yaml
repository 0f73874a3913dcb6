# Where things live. IDOL_ROOT overrides the project root (defaults to the launch directory).
root_dir: ${oc.env:IDOL_ROOT,${hydra:runtime.cwd}}
data_dir: ${paths.root_dir}/data
log_dir: ${paths.root_dir}/outputs
output_dir: ${hydra:runtime.output_dir}
