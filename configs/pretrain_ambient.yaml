# The shipped transfer prior: compact preset, ambient input scene, procedural SVBRDFs.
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
