# A continuation of the shipped ambient prior for a machine with a CUDA GPU (examples/gpu/README.md):
# starts from weights/ambient.safetensors (same compact preset, so fine-tuning costs what it costs
# now) with 16 times the batch, the batches built by 14 CPU processes ahead of the loop. Data as in
# the final ambient stage; the real materials are read from .gpu/data/ (copied there by
# examples/gpu/prepare.sh). The quality bar's six materials stay held out.
# About 130 procedural 256-px materials per second come from 14 cores (0.12 s each on one core of
# an AMD EPYC), so the run is bounded by data, not by the GPU: ~8 steps/s at batch 16 (estimated).
output_dir: runs/pretrain_ambient_gpu
init_weights: weights/ambient.safetensors
scene: ambient
preset: compact
steps: 4000
batch_size: 16
crop_size: 256
lr: 2.0e-4
lr_final: 2.0e-5
warmup_steps: 200
mix_probability: 0.5
map_weight: 1.0
normal_weight: 3.0
material_dirs:
  - .gpu/data/Metal049A_1K-JPG
  - .gpu/data/metal
  - .gpu/data/mossyrock
  - .gpu/data/onyx
  - .gpu/data/cliff_side
  - .gpu/data/interior_concrete_wall_001
  - .gpu/data/rosewood_veneer1
real_fraction: 0.3
seed: 7
val_count: 16
val_every: 250
checkpoint_every: 250
compile_loss: false
ssim_views: 3
threads: 1
device: auto
data_workers: 14
