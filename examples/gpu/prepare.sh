#!/usr/bin/env bash
# Run HERE (not on the GPU machine) before a device call: puts what the GPU run needs but the
# device tool does not send into the git-ignored .gpu/ folder, which the call then carries:
#   - the seven real training materials of stage 6 (../shared does not travel), never committed;
#   - the pytorch-msssim wheel (the GPU image lacks it; pip download works here).
# With --slim it also moves the committed resume checkpoints and result images (about 120 MB)
# to /tmp/swatch_aside, because the tree that travels is capped at 64 MiB; --restore puts them
# back. Then: run(command="bash examples/gpu/pretrain.sh 8", carry=[".gpu"], timeout_s=590).
set -euo pipefail
cd "$(dirname "$0")/../.."
ASIDE=/tmp/swatch_aside
if [[ "${1:-}" == "--restore" ]]; then
  for p in weights/training_logs docs/results; do
    [[ -e "$ASIDE/$p" ]] && mkdir -p "$(dirname "$p")" && mv "$ASIDE/$p" "$p"
  done
  git status --short weights docs | head
  exit 0
fi
DATA=../shared/data
mkdir -p .gpu/data .gpu/whl
for d in ambientcg_via_renderer_rs/Metal049A_1K-JPG ambientcg_via_simonwadsack/metal \
  ambientcg_via_simonwadsack/mossyrock ambientcg_via_simonwadsack/onyx \
  polyhaven_via_edward_h26_personalwebsite/cliff_side \
  polyhaven_via_liminal/interior_concrete_wall_001 \
  polyhaven_via_robotlocomotion_models/rosewood_veneer1; do
  rm -rf ".gpu/data/$(basename "$d")" && cp -r "$DATA/$d" ".gpu/data/"
done
version=$(python -c "import importlib.metadata as m; print(m.version('pytorch-msssim'))")
python -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 \
  --implementation cp -d .gpu/whl "pytorch-msssim==$version"
if [[ "${1:-}" == "--slim" ]]; then
  for p in weights/training_logs docs/results; do
    mkdir -p "$ASIDE/$(dirname "$p")" && mv "$p" "$ASIDE/$p"
  done
fi
# du fails on the files moved aside; count the ones present.
tracked=$({ git ls-files -z | xargs -0 du -cb 2>/dev/null || true; } | tail -1 | cut -f1)
carried=$(du -sb .gpu | cut -f1)
echo "tracked files present: $((tracked / 1048576)) MiB, .gpu: $((carried / 1048576)) MiB (limit 64 MiB together)"
