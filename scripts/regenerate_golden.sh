#!/usr/bin/env bash
# Regenerates tests/golden/paper_results.json and the README's figures (docs/figures/*.png)
# from the current model. Run it only after a deliberate change to the physics or the
# experiments, and say in the commit why the numbers moved; tests/it/golden_results.rs
# compares every fresh run against the golden file.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
cargo run --release -q -p brake_analysis -- paper --out "$out"
cp "$out/results.json" tests/golden/paper_results.json
mkdir -p docs/figures
cp "$out"/*.png docs/figures/
cp "$out/report.md" docs/figures/report.md
echo "tests/golden/paper_results.json and docs/figures/ regenerated"
