# Stage 1 of the shipped ambient (transfer) prior, from random initialisation: compact preset,
# ambient input scene, procedural SVBRDFs. The shipped chain ran 8,000 of its 12,000 steps:
#   swatch pretrain configs/pretrain_ambient.yaml --max-steps 8000
output_dir: runs/pretrain_ambient
scene: ambient
preset: compact
steps: 12000
batch_size: 1
crop_size: 256
lr: 2.0e-4
lr_final: 2.0e-5
warmup_steps: 500
mix_probability: 0.5
val_count: 16
val_every: 500
checkpoint_every: 250
compile_loss: true
ssim_views: 3
threads: 2
