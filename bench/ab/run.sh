#!/bin/bash
# Paired A/B timing of two builds of the engine in one process.
#
# A shared host changes speed by tens of per cent from second to second, so
# two benchmark processes run one after the other measure the host as much as
# the code. This builds both versions into one program (`harness/`), warms up
# the benchmark scene in each, then times bursts of steps of A and B in
# turn (about 4e6 particle-steps each, the order swapped every round) and
# prints the median of the per-round speed ratios B/A with its quartiles.
# An A/A run gives 0.99-1.01 here: smaller differences are not resolved.
#
# Usage: bench/ab/run.sh [--out DIR]   (default DIR: bench/ab; scratch in DIR/work)
# Settings (environment):
#   A=REV        the first build (default HEAD)
#   B=REV        the second build (default: the working tree)
#   N=8000 NU=0.5 THREADS=2 ROUNDS=100
set -euo pipefail
# One block, parsed whole before it runs: an edit of this file while it runs (bash
# reads a script as it goes) cannot change or break the running invocation.
{
source "$(dirname "${BASH_SOURCE[0]}")/../args.sh"
bench_args "$@"
A="${A:-HEAD}"
B="${B:-}"
N="${N:-8000}"
NU="${NU:-0.5}"
THREADS="${THREADS:-2}"
ROUNDS="${ROUNDS:-100}"

# The copies and the harness build live in bench/ab/work (the harness's
# Cargo.toml points there), whatever --out says.
SRC="$HERE/work"
mkdir -p "$SRC"

# Copy the engine's crates of one version into $SRC/<name>, renamed
# shearcell-<crate>-<name> so that both versions link into one program.
copy() {
    local rev="$1" name="$2" dst="$SRC/$2"
    rm -rf "$dst" && mkdir -p "$dst"
    if [ -n "$rev" ]; then
        git -C "$ROOT" archive "$rev" core models diagnostics | tar -x -C "$dst"
    else
        for c in core models diagnostics; do cp -a "$ROOT/$c" "$dst/$c"; done
    fi
    python3 "$HERE/rename.py" "$ROOT/Cargo.toml" "$dst" "$name"
}
copy "$A" a
copy "$B" b
cargo build --release --quiet --manifest-path "$HERE/harness/Cargo.toml" \
    --target-dir "$SRC/target"
# The benchmark scene, from its one definition.
cargo run --release --quiet --manifest-path "$ROOT/Cargo.toml" -- \
    bench --scene --n "$N" --nu "$NU" > "$SRC/scene.toml"
echo "A = ${A}, B = ${B:-working tree}"
"$SRC/target/release/shearcell-ab" "$SRC/scene.toml" "$THREADS" "$ROUNDS" | tee -a "$WORK/ab.log"
exit
}
