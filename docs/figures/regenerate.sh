#!/bin/sh
# Regenerates the figures in docs/figures: the SVGs of the default run of the embedded
# scenario (`swarm-mission` without a scenario), copied here. The test
# crates/mission/tests/docs_match_default_run.rs checks that the committed files equal
# what the binary writes.
set -eu
cd "$(dirname "$0")/../.."
out=$(mktemp -d)
cargo run --release -p mission -- --out "$out"
cp "$out/fig2_tracking.svg" "$out/fig4_strategies.svg" "$out/fig_mission_utility.svg" docs/figures/
rm -rf "$out"
