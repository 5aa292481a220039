#!/usr/bin/env bash
# Real data: the paper's crane1 photo with its strip exemplars, and the on-site
# chain capture → transfer on Deschaintre 2018's real flash photos. Writes out/real/*; the
# preview sheets the README shows are copied to docs/img/ (our own renders, small).
set -euo pipefail
cd "$(dirname "$0")/.."
DATA=../shared/data
OUT=out/real
ITER=${ITER:-400}
mkdir -p "$OUT" docs/img

# 1. Creative-design style: the paper's own large photo and exemplars (gamma 2.2 as in the paper).
swatch transfer "$DATA/deschaintre2020_guided_finetuning/crane1/crane1.png" \
  -e "$DATA/deschaintre2020_guided_finetuning/crane1/crane1_example.png" \
  -o "$OUT/crane1" --iterations "$ITER" --gamma 2.2 --force

# 2. On-site style: two real flash photos → exemplars, then transfer onto a photo of the surface.
swatch capture "$DATA/deschaintre2018_single_image/inputExamples/IMG_20180104_210434.png" -o "$OUT/ex_a" --refine --force
swatch capture "$DATA/deschaintre2018_single_image/inputExamples/IMG_20180104_230238.png" -o "$OUT/ex_b" --refine --force
swatch transfer "$DATA/deschaintre2020_guided_finetuning/crane1/crane1.png" -e "$OUT/ex_a" -e "$OUT/ex_b" \
  -o "$OUT/crane1_captured" --iterations "$ITER" --force

python - <<'PY'
from PIL import Image
for name in ("crane1", "crane1_captured", "ex_a", "ex_b"):
    im = Image.open(f"out/real/{name}/preview.png")
    im.thumbnail((1600, 200))
    im.save(f"docs/img/real_{name}.png")
PY
echo "previews in docs/img/real_*.png"
