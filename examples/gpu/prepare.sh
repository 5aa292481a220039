#!/usr/bin/env bash
# Prepare a checkout for configs/pretrain_ambient_gpu.yaml (see examples/gpu/README.md).
#
#   bash examples/gpu/prepare.sh [DATA_ROOT] [--wheels]
#
# Copies the seven real CC0 training materials of ambient stage 6 from DATA_ROOT (the folder
# holding the ambientcg_via_* and polyhaven_via_* collections; default ../shared/data) into the
# git-ignored .gpu/data/, where the config reads them. They are never committed.
# With --wheels it also downloads the pytorch-msssim wheel of the installed version into
# .gpu/whl/, for a GPU machine without internet access (examples/gpu/pretrain.sh installs it).
set -euo pipefail
cd "$(dirname "$0")/../.."
DATA=../shared/data
WHEELS=0
for arg in "$@"; do
  case "$arg" in
    --wheels) WHEELS=1 ;;
    -h | --help) sed -n 2,10p "$0"; exit 0 ;;
    -*) echo "error: unknown option $arg — use --wheels or --help" >&2; exit 2 ;;
    *) DATA=$arg ;;
  esac
done
if [[ ! -d "$DATA" ]]; then
  echo "error: $DATA: no such folder — pass the folder that holds the CC0 material collections" >&2
  exit 2
fi
mkdir -p .gpu/data
for d in ambientcg_via_renderer_rs/Metal049A_1K-JPG ambientcg_via_simonwadsack/metal \
  ambientcg_via_simonwadsack/mossyrock ambientcg_via_simonwadsack/onyx \
  polyhaven_via_edward_h26_personalwebsite/cliff_side \
  polyhaven_via_liminal/interior_concrete_wall_001 \
  polyhaven_via_robotlocomotion_models/rosewood_veneer1; do
  if [[ ! -d "$DATA/$d" ]]; then
    echo "error: $DATA/$d: material folder missing — check DATA_ROOT" >&2
    exit 2
  fi
  rm -rf ".gpu/data/$(basename "$d")" && cp -r "$DATA/$d" ".gpu/data/"
done
if [[ $WHEELS == 1 ]]; then
  mkdir -p .gpu/whl
  version=$(python -c "import importlib.metadata as m; print(m.version('pytorch-msssim'))")
  python -m pip download -q --no-deps --only-binary=:all: -d .gpu/whl "pytorch-msssim==$version"
fi
echo "prepared .gpu/ ($(du -sh .gpu | cut -f1)): $(ls .gpu/data | wc -l) materials"
if [[ -d .gpu/whl ]]; then echo "wheels: $(ls .gpu/whl | tr '\n' ' ')"; fi
