# Stage 5 of the flash prior (shipped in session 9): continues from stage 4 (copy
# weights/candidates/flash_stage4.* from branch candidates-s8 to weights/flash.* first) with
# stage 2's loss and data, the procedural rust on bare steel now lying in pits (issue 3 §5; see
# configs/pretrain_ambient_stage6.yaml).
output_dir: runs/pretrain_flash_stage5
init_weights: weights/flash.safetensors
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
seed: 5
val_count: 16
val_every: 250
checkpoint_every: 250
compile_loss: true
ssim_views: 3
threads: 1
