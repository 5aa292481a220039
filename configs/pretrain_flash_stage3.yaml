# Stage 3 of the flash prior (measured, not shipped: weights/MODEL_CARD.md): continues from stage 2 with a 3x heavier normal
# term and 30 % crops of seven real CC0 materials from ../shared/data. Only materials that no
# evaluation uses are listed: the six of the transfer quality bar (Bricks102, Ground054, bark,
# facade, metal_plate_02, rusty_metal_05) stay held out (weights/MODEL_CARD.md).
output_dir: runs/pretrain_flash_stage3
init_weights: weights/flash.safetensors
scene: flash
preset: compact
steps: 4000
batch_size: 1
crop_size: 256
lr: 1.0e-4
lr_final: 1.0e-5
warmup_steps: 100
mix_probability: 0.5
map_weight: 1.0
normal_weight: 3.0
material_dirs:
  - ../shared/data/ambientcg_via_renderer_rs/Metal049A_1K-JPG
  - ../shared/data/ambientcg_via_simonwadsack/metal
  - ../shared/data/ambientcg_via_simonwadsack/mossyrock
  - ../shared/data/ambientcg_via_simonwadsack/onyx
  - ../shared/data/polyhaven_via_edward_h26_personalwebsite/cliff_side
  - ../shared/data/polyhaven_via_liminal/interior_concrete_wall_001
  - ../shared/data/polyhaven_via_robotlocomotion_models/rosewood_veneer1
real_fraction: 0.3
seed: 2
val_count: 16
val_every: 250
checkpoint_every: 250
compile_loss: false
ssim_views: 3
threads: 1
