# Stage 4 of the flash prior: continues from stage 2 (the shipped weights) with stage 2's loss and
# data, the procedural rust relief now following the rust colour (issue 3 §5; see
# configs/pretrain_ambient_stage5.yaml). Stage 3's heavier normal term and real crops are not
# reused: that stage lost diffuse and re-rendering and was not shipped.
output_dir: runs/pretrain_flash_stage4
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
seed: 4
val_count: 16
val_every: 250
checkpoint_every: 250
compile_loss: true
ssim_views: 3
threads: 1
