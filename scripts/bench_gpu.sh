#!/usr/bin/env bash
# The GPU figures of the speed issue in one run, for a machine with a CUDA GPU and its own
# torch (the project's dependencies that it lacks come as wheels in .whl/, see below):
#   1. bench_train.py at the paper's settings on the tiny subject (the overrides);
#   2. bench_train.py, paper preset, on a CAPE-sized subject (100 scans): the projected
#      full-schedule time;
#   3. a short fast-preset run, then bench_animate.py at 256 and 128;
#   4. bench_precision.py on the GPU: bf16 and TF32 against float32 (paper sizes).
# JSON and logs go to ${OUT:-out/bench_gpu}. Wheels for a Python 3.12 machine, made on a
# machine with pip access, from the repo root:
#   python3 -m pip download --no-deps --only-binary=:all: --python-version 3.12 \
#     --platform manylinux2014_x86_64 --platform manylinux_2_17_x86_64 -d .whl \
#     trimesh libigl pykdtree smplx roma omegaconf antlr4-python3-runtime imageio-ffmpeg \
#     fast-simplification embreex
set -euo pipefail
OUT=${OUT:-out/bench_gpu}
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1
if [ -d .whl ]; then
  python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/site .whl/*.whl
  export PYTHONPATH=/tmp/site:$PWD/src
else
  export PYTHONPATH=$PWD/src
fi
PY=python3
W=$(mktemp -d)
$PY -c "import torch; print(torch.__version__, torch.cuda.get_device_name(0))" | tee "$OUT/device.txt"
$PY -m scanimate synth --out "$W/tiny" --preset tiny --seed 7
$PY scripts/bench_train.py --subject "$W/tiny" --preset paper --device cuda --iters 20 \
  --json "$OUT/train_paper_tiny.json" skinning.batch_frames=4 skinning.scan_points=8000 \
  skinning.body_points=0 skinning.smooth_triangles=5000 geometry.batch_frames=4 \
  geometry.surface_points=8000 geometry.box_points=2000 geometry.perturbed_points=6229 \
  2>&1 | tee "$OUT/train_paper_tiny.log"
$PY -m scanimate synth --out "$W/cape" --preset default --seed 1
$PY scripts/bench_train.py --subject "$W/cape" --preset paper --device cuda --iters 20 \
  --json "$OUT/train_paper_cape.json" 2>&1 | tee "$OUT/train_paper_cape.log"
$PY -m scanimate train "$W/cape" --out "$W/run" --preset fast --quiet device=cuda
for r in 256 128; do
  $PY scripts/bench_animate.py --run "$W/run" --res $r --frames 100 --device cuda \
    --json "$OUT/animate_$r.json" 2>&1 | tee "$OUT/animate_$r.log"
done
for p in bf16 tf32; do
  $PY scripts/bench_precision.py --device cuda --precision $p --json "$OUT/precision_$p.json" \
    2>&1 | tee "$OUT/precision_$p.log"
done
