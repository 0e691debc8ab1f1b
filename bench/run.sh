#!/usr/bin/env bash
# bench/run.sh — builds spine (release) and runs `spine bench` (default: everything, about
# 2 min 10 s: codec, auth, laws, sim, transport, stack with its signed passes, logger), saving
# the JSON lines and their Markdown table under out/bench/. Extra arguments go to
# `spine bench`, e.g. `bash bench/run.sh stack --stack-s 10`. The network parts need root
# (they make their own private network namespace); the C baselines need gcc, liblcm-dev,
# liblcm-bin (/usr/bin/lcm-gen) and pkg-config.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -p spine
bin="${CARGO_TARGET_DIR:-target}/release/spine"
out="out/bench"
mkdir -p "$out"
stamp="$(date -u +%Y%m%dT%H%M%SZ)"
"$bin" bench "$@" | tee "$out/$stamp.jsonl"
"$bin" bench table --input "$out/$stamp.jsonl" > "$out/$stamp.md"
echo "results: $out/$stamp.jsonl; table: $out/$stamp.md" >&2
