# Final stage of the shipped flash prior: continues from stage 4's output with stage 2's loss and
# data, the procedural rust on bare steel lying in pits. The written weights have their relief
# damped to 0.4x (output_relief_gain; gain chosen on the training stream, weights/MODEL_CARD.md).
output_dir: runs/pretrain_flash_stage5
init_weights: runs/pretrain_flash_stage4/weights.safetensors
output_relief_gain: 0.4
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
