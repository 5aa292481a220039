# Stage 2 of the shipped flash prior: continues from stage 1's output with a 10x stronger direct
# map term, because stage 1's normals were no better than flat ones.
output_dir: runs/pretrain_flash_stage2
init_weights: runs/pretrain_flash/weights.safetensors
scene: flash
preset: compact
steps: 3000
batch_size: 1
crop_size: 256
lr: 1.0e-4
lr_final: 1.0e-5
warmup_steps: 100
mix_probability: 0.5
map_weight: 1.0
seed: 1
val_count: 16
val_every: 250
checkpoint_every: 250
compile_loss: true
ssim_views: 3
threads: 1
