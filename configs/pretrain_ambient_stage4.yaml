# Stage 4 of the ambient prior: continues from stage 3 (the shipped weights at the time) with a
# squared normal error in the map term (normal_l2_weight), which pulls relief that one light leaves
# ambiguous towards the mean of its readings rather than one of them (issue 3 §5: normals vs flat).
# Same data as stage 3: the quality bar's six materials (Bricks102, Ground054, bark, facade,
# metal_plate_02, rusty_metal_05) stay held out (weights/MODEL_CARD.md).
output_dir: runs/pretrain_ambient_stage4
init_weights: weights/ambient.safetensors
scene: ambient
preset: compact
steps: 3000
batch_size: 1
crop_size: 256
lr: 5.0e-5
lr_final: 5.0e-6
warmup_steps: 100
mix_probability: 0.5
map_weight: 1.0
normal_weight: 1.0
normal_l2_weight: 200.0
material_dirs:
  - ../shared/data/ambientcg_via_renderer_rs/Metal049A_1K-JPG
  - ../shared/data/ambientcg_via_simonwadsack/metal
  - ../shared/data/ambientcg_via_simonwadsack/mossyrock
  - ../shared/data/ambientcg_via_simonwadsack/onyx
  - ../shared/data/polyhaven_via_edward_h26_personalwebsite/cliff_side
  - ../shared/data/polyhaven_via_liminal/interior_concrete_wall_001
  - ../shared/data/polyhaven_via_robotlocomotion_models/rosewood_veneer1
real_fraction: 0.3
seed: 3
val_count: 16
val_every: 250
checkpoint_every: 250
compile_loss: false
ssim_views: 3
threads: 1
