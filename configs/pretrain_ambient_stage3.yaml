# Stage 3 of the shipped ambient prior: continues from stage 2's output with a 3x heavier normal
# term and 30 % crops of seven real CC0 materials (ambientCG, Poly Haven; listed below, read
# from the sample-data folder beside the repository). Only materials that no evaluation uses
# are listed.
# The quality bar's six materials (Bricks102, Ground054, bark, facade, metal_plate_02,
# rusty_metal_05) stay held out (weights/MODEL_CARD.md).
output_dir: runs/pretrain_ambient_stage3
init_weights: runs/pretrain_ambient_stage2/weights.safetensors
scene: ambient
preset: compact
steps: 6000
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
