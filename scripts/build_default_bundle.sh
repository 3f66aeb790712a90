#!/usr/bin/env bash
# Rebuild the embedded default bundle (runtime/default_bundle) from the shared data with the
# project's own code. About an hour on 2 cores: activations ~25 min, VQ-VAE ~20 min.
#   scripts/build_default_bundle.sh [DATA_DIR]      (default ../shared/data)
# Needs: pip install torch==2.13.0 && pip install -e '.[train,opensim]'
set -euo pipefail
cd "$(dirname "$0")/.."
DATA=${1:-../shared/data}
CACHE=${CACHE:-cache}
mkdir -p "$CACHE"
bige train dataset "$DATA"/trials/* --out "$CACHE/dataset" --holdout nimble_subject4
bige train activations "$CACHE/dataset" --generic-model "$DATA/models/LaiUhlrich2022.osim" --jobs 2
bige train vqvae --dataset "$CACHE/dataset" --out "$CACHE/models" --iterations 6000
bige train surrogate --dataset "$CACHE/dataset" --vqvae "$CACHE/models/vqvae.pt" --out "$CACHE/models"
rm -rf runtime/default_bundle.new
bige export --checkpoints "$CACHE/models" --dataset "$CACHE/dataset" --out runtime/default_bundle.new
rm -rf runtime/default_bundle && mv runtime/default_bundle.new runtime/default_bundle
bige info
