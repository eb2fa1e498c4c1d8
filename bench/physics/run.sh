#!/usr/bin/env bash
# Same physics after the speed work: the benchmark scene of issue 6 (`shearcell bench
# --scene`), run long by this checkout and by a reference revision from before the speed
# work, and their averages compared within the runs' own error bars (README.md beside
# this file).
#
#   bench/physics/run.sh [--out DIR]
#
# Environment (all optional):
#   REF            reference revision (default ede7556: the serial engine with the plain
#                  Verlet list and pair loop, before any of issue 6's speed work)
#   SIZES          particle counts, each a cube n^3          (default "1000 8000")
#   NUS            solids fractions                           (default "0.3 0.5")
#   SEEDS          seeds: each (N, nu) runs once per seed on each code (default "7 8 9")
#   THREADS        this checkout's thread counts; the reference is serial (default "1 2");
#                  every seed runs on the first, the first seed also on the others (to
#                  check the bits)
#   WARMUP_STRAIN  strain before averaging, from the lattice  (default 10)
#   STRAIN_SMALL   production strain for N < 8000            (default 200)
#   STRAIN_LARGE   production strain for N >= 8000           (default 40)
#   REF_DIR        where the reference is checked out (git worktree, in REF_DIR/src) and
#                  built          (default ${CARGO_TARGET_DIR:-<repo>/target}/physics-ref-<rev>)
#   SKIP_BUILD=1   do not build this checkout (cargo build --release)
#   SHEARCELL      this checkout's executable (default ${CARGO_TARGET_DIR:-<repo>/target}/release/shearcell)
#
# Output: a table on stdout and DIR/results.csv (one row per (N, nu, quantity): each
# code's mean over the seeds, its standard error, and z = difference / combined
# standard error); the runs' folders (summary.json, timeseries.csv) in DIR/work/. DIR
# defaults to this script's folder. The reference is checked out with `git worktree`
# and built in REF_DIR. Exit status 1 if some |z| > 4 or if this checkout's runs on
# different thread counts are not the same to the bit.
set -euo pipefail
# One block, parsed whole before it runs: an edit of this file while it runs (bash
# reads a script as it goes) cannot change or break the running invocation.
{

# shellcheck source=../args.sh
source "$(dirname "${BASH_SOURCE[0]}")/../args.sh"
bench_args "$@"

REF="${REF:-ede7556}"
SIZES="${SIZES:-1000 8000}"
NUS="${NUS:-0.3 0.5}"
SEEDS="${SEEDS:-7 8 9}"
THREADS="${THREADS:-1 2}"
WARMUP_STRAIN="${WARMUP_STRAIN:-10}"
STRAIN_SMALL="${STRAIN_SMALL:-200}"
STRAIN_LARGE="${STRAIN_LARGE:-40}"

log() { echo "[physics] $*" >&2; }

read -r -a SEED_LIST <<< "$SEEDS"
read -r -a THREAD_LIST <<< "$THREADS"

SHEARCELL="${SHEARCELL:-${CARGO_TARGET_DIR:-$ROOT/target}/release/shearcell}"
if [ "${SKIP_BUILD:-0}" != 1 ]; then
    log "building this checkout"
    (cd "$ROOT" && cargo build --release --quiet)
fi

REF_HASH="$(git -C "$ROOT" rev-parse --verify --quiet "$REF^{commit}")" \
    || { echo "run.sh: no commit $REF here (a shallow clone? git fetch --unshallow)" >&2; exit 2; }
REF_REV="$(git -C "$ROOT" rev-parse --short "$REF_HASH")"
REF_DIR="${REF_DIR:-${CARGO_TARGET_DIR:-$ROOT/target}/physics-ref-$REF_REV}"
# Reuse the reference's checkout only if it is that commit, unchanged.
if [ "$(git -C "$REF_DIR/src" rev-parse HEAD 2>/dev/null)" != "$REF_HASH" ] \
    || ! git -C "$REF_DIR/src" diff --quiet HEAD 2>/dev/null; then
    git -C "$ROOT" worktree remove --force "$REF_DIR/src" 2>/dev/null || rm -rf "$REF_DIR/src"
    git -C "$ROOT" worktree prune
    git -C "$ROOT" worktree add --detach "$REF_DIR/src" "$REF_HASH" >&2
fi
log "building the reference $REF_REV"
(cd "$REF_DIR/src" && CARGO_TARGET_DIR="$REF_DIR/target" cargo build --release --quiet)

# Copies of both executables, so that a rebuild while this runs changes nothing.
mkdir -p "$WORK/bin"
cp "$SHEARCELL" "$WORK/bin/head"
cp "$REF_DIR/target/release/shearcell" "$WORK/bin/ref"
HEAD_REV="$(git -C "$ROOT" rev-parse --short HEAD)"
[ -n "$(git -C "$ROOT" status --porcelain --untracked-files=no)" ] && HEAD_REV="$HEAD_REV+changes"
log "this checkout: $HEAD_REV; reference: $REF_REV"

# One run: code label, executable, scene file, extra arguments.
run() {
    local label="$1" bin="$2" scene="$3"
    shift 3
    local dir="$WORK/$label"
    log "$label"
    "$bin" run "$scene" --out "$dir" --quiet "$@" > "$dir.log" 2>&1 \
        || { cat "$dir.log" >&2; exit 1; }
}

CASES=()
for n in $SIZES; do
    for nu in $NUS; do
        strain="$STRAIN_SMALL"
        [ "$n" -ge 8000 ] && strain="$STRAIN_LARGE"
        for seed in "${SEED_LIST[@]}"; do
            scene="$WORK/scene-$n-$nu-s$seed.toml"
            "$WORK/bin/head" bench --scene --n "$n" --nu "$nu" \
                | sed -e "s/^seed = .*/seed = $seed/" \
                      -e "s/^warmup_time = .*/warmup_strain = $WARMUP_STRAIN/" \
                      -e "s/^production_time = .*/production_strain = $strain/" > "$scene"
            for line in "seed = $seed" "warmup_strain = $WARMUP_STRAIN" "production_strain = $strain"; do
                grep -qxF "$line" "$scene" \
                    || { echo "run.sh: could not set '$line' in the scene of bench --scene" >&2; exit 1; }
            done
            run "ref-$n-$nu-s$seed" "$WORK/bin/ref" "$scene"
            for t in "${THREAD_LIST[@]}"; do
                if [ "$seed" = "${SEED_LIST[0]}" ] || [ "$t" = "${THREAD_LIST[0]}" ]; then
                    run "head-$n-$nu-s$seed-t$t" "$WORK/bin/head" "$scene" --threads "$t"
                fi
            done
        done
        CASES+=("$n:$nu")
    done
done

python3 "$HERE/compare.py" "$WORK" "$OUT/results.csv" "$HEAD_REV" "$REF_REV" \
    "${SEED_LIST[*]}" "${THREAD_LIST[*]}" "${CASES[@]}"
exit
}
