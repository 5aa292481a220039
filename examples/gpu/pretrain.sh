#!/usr/bin/env bash
# Train configs/pretrain_ambient_gpu.yaml on this machine's GPU(s), after examples/gpu/prepare.sh.
#
#   bash examples/gpu/pretrain.sh [--minutes M | --steps N] [--gpus G] [--resume]
#
# One GPU (default): stops after M minutes (default 8) or N steps, checkpointing first.
# Several GPUs: runs under torchrun with G processes and needs --steps (each process measures
# its own time, so a time limit could stop them one step apart and leave them waiting).
# Then copies the weights, curves and log to $OUT (default out/gpu).
set -euo pipefail
cd "$(dirname "$0")/../.."
MINUTES=8
STEPS=""
GPUS=1
RESUME=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --minutes) MINUTES=$2; shift 2 ;;
    --steps) STEPS=$2; MINUTES=""; shift 2 ;;
    --gpus) GPUS=$2; shift 2 ;;
    --resume) RESUME=(--resume); shift ;;
    -h | --help) sed -n 2,9p "$0"; exit 0 ;;
    *) echo "error: unknown argument $1 — see --help" >&2; exit 2 ;;
  esac
done
if [[ $GPUS -gt 1 && -z $STEPS ]]; then
  echo "error: --gpus $GPUS needs a step limit — pass --steps N (e.g. --steps 4000)" >&2
  exit 2
fi
OUT=${OUT:-out/gpu}
mkdir -p "$OUT"
# Without internet access: the wheels prepare.sh --wheels downloaded, installed aside.
if compgen -G ".gpu/whl/*.whl" > /dev/null && ! python3 -c "import pytorch_msssim" 2> /dev/null; then
  python3 -m pip install -q --no-index --no-deps --no-compile --target .gpu/site .gpu/whl/*.whl
  export PYTHONPATH=$PWD/.gpu/site${PYTHONPATH:+:$PYTHONPATH}
fi
# The checkout's own code, whether or not `pip install -e .` was run.
export PYTHONPATH=$PWD/src${PYTHONPATH:+:$PYTHONPATH} PYTHONUNBUFFERED=1
nvidia-smi -L || true
python3 -c "import torch; print('torch', torch.__version__, 'cuda', torch.cuda.is_available())"
LIMIT=(--max-steps "$STEPS")
[[ -n $MINUTES ]] && LIMIT=(--max-minutes "$MINUTES")
ARGS=(pretrain configs/pretrain_ambient_gpu.yaml "${LIMIT[@]}" "${RESUME[@]}" --no-progress)
if [[ $GPUS -gt 1 ]]; then
  torchrun --standalone --nproc_per_node="$GPUS" -m swatch "${ARGS[@]}" 2>&1 | tee "$OUT/train.log"
else
  python3 -m swatch "${ARGS[@]}" 2>&1 | tee "$OUT/train.log"
fi
run=runs/pretrain_ambient_gpu
for f in weights.safetensors weights.json best.safetensors best.json val.csv train.csv loss_curve.png; do
  if [[ -f "$run/$f" ]]; then cp "$run/$f" "$OUT/"; fi
done
ls -la "$OUT"
