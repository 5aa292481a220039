# Stage 4 of the shipped flash prior (the chain has no stage 3: one with a heavier normal term and
# real crops lost diffuse and re-rendering, docs/decisions.md): continues from stage 2's
# output with stage 2's loss and data, the procedural rust relief following the rust colour.
output_dir: runs/pretrain_flash_stage4
init_weights: runs/pretrain_flash_stage2/weights.safetensors
scene: flash
preset: compact
steps: 4000
batch_size: 1
crop_size: 256
lr: 5.0e-5
lr_final: 5.0e-6
warmup_steps: 100
mix_probability: 0.5
map_weight: 1.0
seed: 4
val_count: 16
val_every: 250
checkpoint_every: 250
compile_loss: true
ssim_views: 3
threads: 1
