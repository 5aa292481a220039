# Stage 5 of the shipped ambient prior (the chain has no stage 4: one with a squared normal term
# was measured and not kept, docs/decisions.md): continues from stage 3's output on
# stage 3's data, with the procedural rust relief following the rust colour (the net had
# learned to invent relief from rust colour contrast). Lower learning rate than stage 3, since
# this stage only corrects a data flaw.
# The quality bar's six materials (Bricks102, Ground054, bark, facade, metal_plate_02,
# rusty_metal_05) stay held out (weights/MODEL_CARD.md).
output_dir: runs/pretrain_ambient_stage5
init_weights: runs/pretrain_ambient_stage3/weights.safetensors
scene: ambient
preset: compact
steps: 4000
batch_size: 1
crop_size: 256
lr: 5.0e-5
lr_final: 5.0e-6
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
seed: 4
val_count: 16
val_every: 250
checkpoint_every: 250
compile_loss: true
ssim_views: 3
threads: 1
