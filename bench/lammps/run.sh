#!/usr/bin/env bash
# shearcell vs LAMMPS on the benchmark scene of issue 6 (see README.md beside this file).
#
#   bench/lammps/run.sh [--out DIR]
#
# Environment (all optional):
#   SIZES        particle counts, each a cube n^3          (default "125 1000 8000 64000")
#   NUS          solids fractions, < pi/6 (sc lattice)      (default "0.3 0.5")
#   THREADS      thread / rank counts                        (default "1 2")
#   REPS         repetitions per (N, nu, threads); medians   (default 3)
#   WARMUP       LAMMPS warm-up steps from the lattice       (default 20000 = strain 2)
#   STEPS        LAMMPS timed steps at every N (default: WORK_SMALL/N for N < 8000,
#                WORK_LARGE/N for N >= 8000, at least 1000)
#   WORK_SMALL   particle-steps per timed run for N < 8000   (default 3e7)
#   WORK_LARGE   particle-steps per timed run for N >= 8000  (default 1.5e8)
#   SEED         LAMMPS velocity seed                        (default 12345)
#   LMP_SKIN     LAMMPS neighbour skin (default by N: 0.15 for N <= 1000, 0.25 for
#                N <= 8000, 0.4 above; see README.md)
#   WAIT_IDLE    before each timed run wait until this fraction of the CPUs is idle
#                (sampled over 1 s; default 0.8; 0 = do not wait) ...
#   WAIT_MAX     ... but at most this many seconds            (default 120)
#   LMP          LAMMPS executable (default: lmp, lmp_serial or lmp_stable on PATH;
#                Debian's lammps is installed with apt-get if none is found)
#   PAIRED_ROUNDS  rounds of `shearcell bench --paired` at the cube N >= 4096 of SIZES after
#                the main runs: one thread against each THREADS count above 1 in turns, in
#                one process, so that both see the same host, and against T one-thread
#                copies stepping at once: what the cores allow (default 30; 0 = skip)
#   SKIP_BUILD=1 do not run cargo build --release
#   SHEARCELL    shearcell executable (default ${CARGO_TARGET_DIR:-<repo>/target}/release/shearcell)
#   SHEARCELL_ARGS  extra arguments for `shearcell bench`
#
# Output: a table on stdout, DIR/results.csv (medians, one row per (N, nu, threads), with
# each code's speed-up over its own one-thread rate) and DIR/runs.csv (every run of both
# codes), DIR/cores.csv (`shearcell bench --cores` after each many-thread run) and, with
# PAIRED_ROUNDS > 0, a second table and DIR/paired.csv (shearcell's paired speed-ups, the
# copies' gain and the speed-up over it; its JSON and log in DIR/work). DIR defaults to this script's folder.
set -euo pipefail
# One block, parsed whole before it runs: an edit of this file while it runs (bash
# reads a script as it goes) cannot change or break the running invocation.
{

# shellcheck source=../args.sh
source "$(dirname "${BASH_SOURCE[0]}")/../args.sh"
bench_args "$@"

SIZES="${SIZES:-125 1000 8000 64000}"
NUS="${NUS:-0.3 0.5}"
THREADS="${THREADS:-1 2}"
REPS="${REPS:-3}"
WARMUP="${WARMUP:-20000}"
WORK_SMALL="${WORK_SMALL:-3e7}"
WORK_LARGE="${WORK_LARGE:-1.5e8}"
SEED="${SEED:-12345}"
INPUT="$HERE/in.shear"

log() { echo "[run.sh] $*" >&2; }

# ---------------------------------------------------------------- LAMMPS executable
find_lmp() {
    if [ -n "${LMP:-}" ]; then command -v "$LMP" && return 0; return 1; fi
    local c
    for c in lmp lmp_serial lmp_stable; do
        if command -v "$c" >/dev/null 2>&1; then command -v "$c"; return 0; fi
    done
    return 1
}
if ! LMP_BIN="$(find_lmp)"; then
    log "no LAMMPS executable found: installing Debian's lammps"
    SUDO=""
    if [ "$(id -u)" != 0 ]; then SUDO="sudo"; fi
    $SUDO apt-get update
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y lammps
    LMP_BIN="$(find_lmp)" || { log "lammps installed but no lmp executable found"; exit 1; }
fi
LMP_VERSION="$("$LMP_BIN" -h 2>/dev/null | sed -n 's/^Large-scale Atomic\/Molecular Massively Parallel Simulator - //p' | head -1)"
LMP_PACKAGES="$("$LMP_BIN" -h 2>/dev/null | sed -n '/^Installed packages:/,/^List of individual/p' | sed '1d;$d' | tr -s ' \n' ' ')"
log "LAMMPS: $LMP_BIN ($LMP_VERSION)"

# How LAMMPS runs on T > 1 threads: the OPENMP (USER-OMP) package if built in
# (-sf omp -pk omp T), else MPI ranks (mpirun -np T), else not at all.
LMP_OMP=0
case " $LMP_PACKAGES " in *" OPENMP "*|*" USER-OMP "*) LMP_OMP=1 ;; esac
MPIRUN=()
if command -v mpirun >/dev/null 2>&1; then
    MPIRUN=(mpirun)
    if [ "$(id -u)" = 0 ]; then MPIRUN+=(--allow-run-as-root); fi
    if ! OMP_NUM_THREADS=1 "${MPIRUN[@]}" -np 2 "$LMP_BIN" -h >/dev/null 2>&1; then MPIRUN=(); fi
fi
parallel_mode() { # threads -> serial | omp | mpi | none
    if [ "$1" = 1 ]; then echo serial
    elif [ "$LMP_OMP" = 1 ]; then echo omp
    elif [ ${#MPIRUN[@]} -gt 0 ]; then echo mpi
    else echo none; fi
}
log "LAMMPS parallel runs: $(parallel_mode 2) (OPENMP package: $LMP_OMP, mpirun: ${MPIRUN[*]:-none})"

# ---------------------------------------------------------------- shearcell executable
if [ "${SKIP_BUILD:-0}" != 1 ]; then
    log "cargo build --release in $ROOT"
    if ! (cd "$ROOT" && cargo build --release >&2); then
        log "cargo build failed: LAMMPS column only"
    fi
fi
SHEARCELL="${SHEARCELL:-${CARGO_TARGET_DIR:-$ROOT/target}/release/shearcell}"
HAVE_SC=0
if [ -x "$SHEARCELL" ] && "$SHEARCELL" bench --help >/dev/null 2>&1; then
    HAVE_SC=1
else
    log "NOTE: '$SHEARCELL bench --help' fails: shearcell bench is not available, LAMMPS column only"
fi
read -r -a SC_EXTRA <<< "${SHEARCELL_ARGS:-}"

# ---------------------------------------------------------------- helpers
PY="$WORK/bench_helpers.py"
cat > "$PY" <<'PYEOF'
import json, math, re, resource, statistics, subprocess, sys, time

def proc_stat():
    """The machine's CPU times from /proc/stat, in ticks: user nice system idle iowait
    irq softirq steal (steal: a virtual CPU ready to run while the hypervisor ran
    something else); None where there is no /proc/stat."""
    try:
        return [int(x) for x in open("/proc/stat").readline().split()[1:9]]
    except (OSError, ValueError):
        return None

def cpu_times():
    """All CPU ticks so far, and those the host stole (None: see proc_stat)."""
    v = proc_stat()
    return (sum(v), v[7]) if v else None

def timed(argv_file, rss_file, cmd):
    """Run cmd, write its largest max-RSS of any of its processes, its wall time and
    the fraction of all CPU time the host stole meanwhile."""
    before = cpu_times()
    t0 = time.perf_counter()
    rc = subprocess.call(cmd)
    wall = time.perf_counter() - t0
    after = cpu_times()
    rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024  # kB on Linux
    # The counters tick 100 times a second per CPU: below half a second of them the
    # share is mostly rounding, and left out.
    steal = float("nan")
    if before and after and after[0] - before[0] >= 100:
        steal = (after[1] - before[1]) / (after[0] - before[0])
    with open(rss_file, "w") as f:
        f.write(f"{rss} {wall:.3f} {steal:.5f}\n")
    return rc

def lammps(screen):
    """Figures of the LAST run command in a LAMMPS screen file, as key=value words."""
    text = open(screen).read()
    loops = re.findall(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", text)
    if not loops:
        raise SystemExit(f"no 'Loop time' line in {screen}")
    secs, procs, steps, atoms = loops[-1]
    secs, procs, steps, atoms = float(secs), int(procs), int(steps), int(atoms)
    tail = text[text.rfind("Loop time of"):]
    head = text[:text.rfind("Loop time of")]
    mem = re.findall(r"Per MPI rank memory allocation \(min/avg/max\) = ([0-9.]+) \| ([0-9.]+) \| ([0-9.]+) Mbytes", head)
    cpu = re.search(r"([0-9.]+)% CPU use", tail)
    sec = {}
    for name in ("Pair", "Neigh", "Comm", "Modify", "Output", "Other"):
        m = re.search(rf"^{name}\s*\|(.*)$", tail, re.M)
        if m:
            cols = [c.strip() for c in m.group(1).split("|")]
            sec[name.lower()] = float(cols[1]) if cols[1] else float("nan")
    neigh = re.search(r"Ave neighs/atom = ([0-9.]+)", tail)
    builds = re.search(r"Neighbor list builds = (\d+)", tail)
    danger = re.search(r"Dangerous builds = (\d+)", tail)
    mark = re.search(r"SHEARCELL_BENCH .* lost=(\S+) xy=(\S+) pxy=(\S+)", tail)
    out = {
        "seconds": secs, "procs": procs, "steps": steps, "atoms": atoms,
        "psps": atoms * steps / secs,
        "mem_mb_avg": float(mem[-1][1]) if mem else float("nan"),
        "cpu_pct": float(cpu.group(1)) if cpu else float("nan"),
        "neighs_per_atom": float(neigh.group(1)) if neigh else float("nan"),
        "builds": int(builds.group(1)) if builds else -1,
        "dangerous": int(danger.group(1)) if danger else -1,
        "lost": mark.group(1) if mark else "?",
        "pxy": mark.group(3) if mark else "?",
    }
    for k, v in sec.items():
        out["t_" + k] = v
    print(" ".join(f"{k}={v}" for k, v in out.items()))

def shearcell(path, n, nu, threads):
    data = json.load(open(path))
    recs = data.get("records", data if isinstance(data, list) else [])
    pick = [r for r in recs if int(r.get("n", -1)) == n and abs(float(r.get("nu", -1)) - nu) < 1e-9
            and int(r.get("threads", -1)) == threads] or recs
    if not pick:
        raise SystemExit(f"no record in {path}")
    r = pick[0]
    s = r.get("seconds", {}) or {}
    out = {"psps": r["particle_steps_per_second"], "steps": r.get("steps", ""),
           "peak_rss_bytes": r.get("peak_rss_bytes", float("nan"))}
    for k in ("neighbour", "forces", "integration", "observers"):
        out["t_" + k] = s.get(k, "")
    print(" ".join(f"{k}={v}" for k, v in out.items()))

def cores(path):
    """The probe's figures as a CSV tail: alone, fastest, slowest (ns/sphere), balanced, even."""
    c = json.load(open(path))["cores"]
    print(f'{c["alone_ns"]:.4g},{c["busy_ns"][0]:.4g},{c["busy_ns"][1]:.4g},{c["balanced"]:.4f},{c["even"]:.4f}')

def summarise(runs_csv, results_csv, note, cores_csv=""):
    import csv, os
    rows = list(csv.DictReader(open(runs_csv)))
    probes = list(csv.DictReader(open(cores_csv))) if cores_csv and os.path.exists(cores_csv) else []
    def allowed(k, field):
        vals = [float(p[field]) for p in probes if (int(p["n"]), float(p["nu"]), int(p["threads"])) == k]
        return statistics.median(vals) if vals else float("nan")
    keys = []
    for r in rows:
        k = (int(r["n"]), float(r["nu"]), int(r["threads"]))
        if k not in keys:
            keys.append(k)
    def med(code, k, field):
        vals = [float(r[field]) for r in rows if r["code"] == code and
                (int(r["n"]), float(r["nu"]), int(r["threads"])) == k and r.get(field) not in (None, "", "nan")]
        vals = [v for v in vals if not math.isnan(v)]
        return statistics.median(vals) if vals else float("nan")
    def stolen(k):
        vals = [float(r["host_steal"]) for r in rows if (int(r["n"]), float(r["nu"]), int(r["threads"])) == k
                and r.get("host_steal") not in (None, "", "nan")]
        return statistics.median(vals) if vals else float("nan")
    def first(code, k, field):
        for r in rows:
            if r["code"] == code and (int(r["n"]), float(r["nu"]), int(r["threads"])) == k:
                return r[field]
        return ""
    cols = ["n", "nu", "threads", "lammps_mode", "lammps_skin", "reps", "lammps_psps", "shearcell_psps", "ratio",
            "lammps_rss_bytes_per_particle", "shearcell_rss_bytes_per_particle",
            "lammps_own_estimate_bytes_per_particle", "lammps_cpu_pct", "lammps_steps", "shearcell_steps",
            "lammps_speedup", "shearcell_speedup", "cores_allow_balanced", "cores_allow_even", "host_steal_pct"]
    out = []
    for k in keys:
        n, nu, th = k
        lp, sp = med("lammps", k, "psps"), med("shearcell", k, "psps")
        lr, sr = med("lammps", k, "rss_total_bytes"), med("shearcell", k, "rss_total_bytes")
        le = med("lammps", k, "own_mem_bytes")
        reps = sum(1 for r in rows if r["code"] == "lammps" and (int(r["n"]), float(r["nu"]), int(r["threads"])) == k)
        out.append({"n": n, "nu": nu, "threads": th, "lammps_mode": first("lammps", k, "mode"),
                    "lammps_skin": first("lammps", k, "skin"), "reps": reps,
                    "lammps_psps": lp, "shearcell_psps": sp,
                    "ratio": sp / lp if lp == lp and sp == sp and lp > 0 else float("nan"),
                    "lammps_rss_bytes_per_particle": lr / n, "shearcell_rss_bytes_per_particle": sr / n,
                    "lammps_own_estimate_bytes_per_particle": le / n,
                    "lammps_cpu_pct": med("lammps", k, "cpu_pct"),
                    "lammps_steps": first("lammps", k, "steps"), "shearcell_steps": first("shearcell", k, "steps"),
                    "cores_allow_balanced": allowed(k, "balanced"), "cores_allow_even": allowed(k, "even"),
                    "host_steal_pct": 100 * stolen(k)})
    # Each code's speed-up over its own one-thread rate at the same (N, nu): the ratio of the medians.
    one = {(r["n"], r["nu"]): r for r in out if r["threads"] == 1}
    for r in out:
        base = one.get((r["n"], r["nu"]))
        for code in ("lammps", "shearcell"):
            b = base[f"{code}_psps"] if base and r["threads"] > 1 else float("nan")
            r[f"{code}_speedup"] = r[f"{code}_psps"] / b if b == b and b > 0 else float("nan")
    with open(results_csv, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for r in out:
            w.writerow({c: (f"{r[c]:.6g}" if isinstance(r[c], float) else r[c]) for c in cols})
    def g(x, fmt):
        return "-".rjust(int(fmt.split(".")[0])) if x != x else format(x, fmt)
    print(f"{'N':>6} {'nu':>4} {'thr':>3} {'LAMMPS p-steps/s':>16} {'shearcell p-steps/s':>19} "
          f"{'ratio':>6} {'LAMMPS B/particle':>17} {'shearcell B/particle':>20} {'LAMMPS CPU%':>11} "
          f"{'LAMMPS x1thr':>12} {'shearcell x1thr':>15} {'cores allow':>11} {'steal %':>7}")
    for r in out:
        print(f"{r['n']:>6} {r['nu']:>4} {r['threads']:>3} {g(r['lammps_psps'], '16.3e')} "
              f"{g(r['shearcell_psps'], '19.3e')} {g(r['ratio'], '6.2f')} "
              f"{g(r['lammps_rss_bytes_per_particle'], '17.0f')} {g(r['shearcell_rss_bytes_per_particle'], '20.0f')} "
              f"{g(r['lammps_cpu_pct'], '11.1f')} {g(r['lammps_speedup'], '12.2f')} "
              f"{g(r['shearcell_speedup'], '15.2f')} {g(r['cores_allow_balanced'], '11.2f')} "
              f"{g(r['host_steal_pct'], '7.2f')}")
    print("(B/particle = peak RSS of the whole process(es) / N; LAMMPS with T MPI ranks: T x the largest rank's RSS;")
    print(" x1thr = each code's rate over its own one-thread rate at the same N and nu, ratio of the medians;")
    print(" cores allow = median over the reps of `shearcell bench --cores` run right after each T-thread shearcell")
    print(" run: the speed-up the cores' speeds allowed the kick-drift then, with shares matched to them;")
    print(" steal % = median over both codes' runs of the share of all CPU time the host stole during each")
    print(" run (/proc/stat), on all CPUs together; see README.md)")
    if note:
        print(note)

def cpu_idle(interval=1.0):
    def snap():
        v = proc_stat()
        return v[3] + v[4], sum(v)  # idle + iowait, total
    i0, t0 = snap()
    time.sleep(interval)
    i1, t1 = snap()
    return (i1 - i0) / max(1, t1 - t0)

def wait_idle(threshold, max_wait):
    start = time.time()
    idle = cpu_idle()
    while idle < threshold and time.time() - start < max_wait:
        time.sleep(2.0)
        idle = cpu_idle()
    print(f"{idle:.2f} {time.time() - start:.0f}")

def paired(json_path, csv_path):
    """The records of `shearcell bench --paired --json` as CSV."""
    import csv
    rows = json.load(open(json_path))["paired"]
    with open(csv_path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["n", "nu", "threads", "skin", "inner_skin", "rounds", "steps_per_burst",
                    "one_thread_psps", "many_threads_psps", "speedup_q1", "speedup_median",
                    "speedup_q3", "copies_gain_q1", "copies_gain_median", "copies_gain_q3",
                    "of_copies_q1", "of_copies_median", "of_copies_q3", "same_state"])
        for p in rows:
            w.writerow([p["n"], p["nu"], p["threads"], p["skin"], p["inner_skin"], p["rounds"],
                        p["steps_per_burst"], f'{p["one_thread"]:.6g}', f'{p["many_threads"]:.6g}',
                        *(f"{x:.4f}" for x in p["speedup"] + p["copies"] + p["of_copies"]),
                        p["same_state"]])

if __name__ == "__main__":
    what = sys.argv[1]
    if what == "wait_idle":
        wait_idle(float(sys.argv[2]), float(sys.argv[3]))
    elif what == "timed":
        sys.exit(timed(None, sys.argv[2], sys.argv[3:]))
    elif what == "lammps":
        lammps(sys.argv[2])
    elif what == "shearcell":
        shearcell(sys.argv[2], int(sys.argv[3]), float(sys.argv[4]), int(sys.argv[5]))
    elif what == "cores":
        cores(sys.argv[2])
    elif what == "summarise":
        summarise(*sys.argv[2:6])
    elif what == "paired":
        paired(sys.argv[2], sys.argv[3])
PYEOF

cube_root() { # exact integer cube root, or fail
    python3 -c "import sys; n=int(sys.argv[1]); c=round(n**(1/3)); print(c) if c**3==n else sys.exit(1)" "$1"
}
nu_fits() { # a solids fraction that a simple cubic lattice of unit spheres holds (nu < pi/6)
    python3 -c "import math,sys; sys.exit(0 if float(sys.argv[1]) < math.pi/6 else 1)" "$1"
}
steps_for() {
    if [ -n "${STEPS:-}" ]; then echo "$STEPS"; return; fi
    python3 -c "import sys; n=int(sys.argv[1]); w=float(sys.argv[2] if n<8000 else sys.argv[3]); print(max(1000, int(round(w/n, -2))))" "$1" "$WORK_SMALL" "$WORK_LARGE"
}
WAIT_IDLE="${WAIT_IDLE:-0.8}"
WAIT_MAX="${WAIT_MAX:-120}"
settle() { # wait (bounded) for idle CPUs before a timed run; warn when they stay busy
    if python3 -c "import sys; sys.exit(0 if float(sys.argv[1]) > 0 else 1)" "$WAIT_IDLE"; then
        local idle waited
        read -r idle waited <<< "$(python3 "$PY" wait_idle "$WAIT_IDLE" "$WAIT_MAX")"
        if python3 -c "import sys; sys.exit(0 if float(sys.argv[1]) < float(sys.argv[2]) else 1)" "$idle" "$WAIT_IDLE"; then
            log "  CPUs only ${idle} idle after ${waited} s of waiting: other work will slow this run"
        elif [ "$waited" != 0 ]; then
            log "  waited ${waited} s for idle CPUs"
        fi
    fi
}
skin_for() {
    if [ -n "${LMP_SKIN:-}" ]; then echo "$LMP_SKIN"; return; fi
    if [ "$1" -le 1000 ]; then echo 0.15; elif [ "$1" -le 8000 ]; then echo 0.25; else echo 0.4; fi
}
kv() { # key from a "k=v k=v" line
    tr ' ' '\n' <<< "$1" | sed -n "s/^$2=//p"
}

RUNS="$OUT/runs.csv"
echo "code,n,nu,threads,rep,mode,skin,steps,seconds,psps,rss_total_bytes,own_mem_bytes,cpu_pct,neighs_per_atom,builds,lost,pxy,t_neighbour,t_forces,t_integration,t_comm,t_other,host_steal" > "$RUNS"

run_lammps() { # n_cells nu threads rep -> appends to runs.csv
    local nc="$1" nu="$2" th="$3" rep="$4" n=$(( $1 * $1 * $1 ))
    local mode steps screen rssf info rss wall
    mode="$(parallel_mode "$th")"
    [ "$mode" = none ] && { log "LAMMPS: no way to run on $th threads here; skipped"; return 0; }
    steps="$(steps_for "$n")"
    screen="$WORK/lmp_${n}_${nu}_${th}_${rep}.screen"
    rssf="$WORK/lmp_${n}_${nu}_${th}_${rep}.rss"
    local cmd=()
    case "$mode" in
        serial) cmd=(env OMP_NUM_THREADS=1 "$LMP_BIN") ;;
        omp)    cmd=(env OMP_NUM_THREADS="$th" "$LMP_BIN" -sf omp -pk omp "$th") ;;
        mpi)    cmd=(env OMP_NUM_THREADS=1 "${MPIRUN[@]}" -np "$th" "$LMP_BIN") ;;
    esac
    settle
    (cd "$WORK" && python3 "$PY" timed "$rssf" "${cmd[@]}" -in "$INPUT" -log none -nocite -screen "$screen" \
        -var n "$nc" -var nu "$nu" -var steps "$steps" -var seed "$SEED" -var skin "$(skin_for "$n")" \
        -var mode load -var rst "$WORK/warm_${n}_${nu}_${WARMUP}_${SEED}.restart") \
        || { log "LAMMPS failed (N=$n nu=$nu threads=$th): see $screen"; tail -5 "$screen" >&2; return 0; }
    info="$(python3 "$PY" lammps "$screen")"
    read -r rss wall steal < "$rssf"
    local procs; procs="$(kv "$info" procs)"
    # with MPI every rank holds a copy of the program: count all ranks
    local rss_total own
    if [ "$mode" = mpi ]; then rss_total=$(( rss * procs )); else rss_total=$rss; fi
    own="$(python3 -c "print(round(float('$(kv "$info" mem_mb_avg)')*$procs*1048576))")"
    echo "lammps,$n,$nu,$th,$rep,$mode,$(skin_for "$n"),$(kv "$info" steps),$(kv "$info" seconds),$(kv "$info" psps),$rss_total,$own,$(kv "$info" cpu_pct),$(kv "$info" neighs_per_atom),$(kv "$info" builds),$(kv "$info" lost),$(kv "$info" pxy),$(kv "$info" t_neigh),$(kv "$info" t_pair),$(kv "$info" t_modify),$(kv "$info" t_comm),$(kv "$info" t_other),$steal" >> "$RUNS"
    log "LAMMPS    N=$n nu=$nu threads=$th ($mode, skin $(skin_for "$n")) rep=$rep: $(kv "$info" psps) particle-steps/s, CPU $(kv "$info" cpu_pct)%, lost=$(kv "$info" lost), pxy=$(kv "$info" pxy)"
    if [ "$(kv "$info" dangerous)" != 0 ]; then log "  WARNING: $(kv "$info" dangerous) dangerous neighbour builds"; fi
}

run_shearcell() { # n nu threads rep
    local n="$1" nu="$2" th="$3" rep="$4"
    local json="$WORK/sc_${n}_${nu}_${th}_${rep}.json" rssf="$WORK/sc_${n}_${nu}_${th}_${rep}.rss" info rss wall
    settle
    if ! python3 "$PY" timed "$rssf" "$SHEARCELL" bench --json "$json" --n "$n" --nu "$nu" --threads "$th" \
            "${SC_EXTRA[@]}" > "$WORK/sc_${n}_${nu}_${th}_${rep}.out" 2>&1; then
        log "shearcell bench failed (N=$n nu=$nu threads=$th): see $WORK/sc_${n}_${nu}_${th}_${rep}.out"
        return 0
    fi
    info="$(python3 "$PY" shearcell "$json" "$n" "$nu" "$th")"
    read -r rss wall steal < "$rssf"
    local peak; peak="$(kv "$info" peak_rss_bytes)"
    [ -z "$peak" ] || [ "$peak" = nan ] && peak="$rss"
    echo "shearcell,$n,$nu,$th,$rep,threads,,$(kv "$info" steps),,$(kv "$info" psps),$peak,,,,,,,$(kv "$info" t_neighbour),$(kv "$info" t_forces),$(kv "$info" t_integration),,$(kv "$info" t_observers),$steal" >> "$RUNS"
    log "shearcell N=$n nu=$nu threads=$th rep=$rep: $(kv "$info" psps) particle-steps/s"
    if [ "$th" -gt 1 ]; then probe_cores "$n" "$nu" "$th" "$rep"; fi
}

CORES="$OUT/cores.csv"
echo "n,nu,threads,rep,alone_ns,fastest_ns,slowest_ns,balanced,even" > "$CORES"
probe_cores() { # n nu threads rep: how fast the cores run now (appends to cores.csv)
    local json="$WORK/cores_${1}_${2}_${3}_${4}.json" row
    if "$SHEARCELL" bench --cores --threads "$3" --json "$json" > "$WORK/cores_${1}_${2}_${3}_${4}.out" 2>&1 \
            && row="$(python3 "$PY" cores "$json")"; then
        echo "$1,$2,$3,$4,$row" >> "$CORES"
        log "  the cores allowed a speed-up of $(cut -d, -f4 <<< "$row") on $3 threads then (alone, fastest, slowest ns/sphere: $(cut -d, -f1-3 <<< "$row"))"
    else
        log "  shearcell bench --cores failed: see $WORK/cores_${1}_${2}_${3}_${4}.out"
    fi
}

# ---------------------------------------------------------------- the runs
log "sizes: $SIZES; nu: $NUS; threads: $THREADS; reps: $REPS; LAMMPS warm-up $WARMUP steps"
log "load now: $(cut -d' ' -f1-3 /proc/loadavg) (other work on the 2 cores slows both codes)"
for n in $SIZES; do
    nc="$(cube_root "$n")" || { log "N=$n is not a cube (sc lattice n^3): skipped"; continue; }
    for nu in $NUS; do
        if ! nu_fits "$nu"; then
            log "nu=$nu does not fit a simple cubic lattice of unit spheres (nu < pi/6): skipped"; continue
        fi
        # One untimed LAMMPS warm-up from the lattice per (N, nu), shared by its timed runs.
        # Kept in work/ and reused by later invocations while in.shear is unchanged.
        rst="$WORK/warm_${n}_${nu}_${WARMUP}_${SEED}.restart"
        if [ -s "$rst" ] && [ "$rst" -nt "$INPUT" ]; then
            log "LAMMPS warm-up N=$n nu=$nu: reusing $rst"
        else
            log "LAMMPS warm-up N=$n nu=$nu: $WARMUP steps"
            if ! (cd "$WORK" && OMP_NUM_THREADS=1 "$LMP_BIN" -in "$INPUT" -log none -nocite \
                    -screen "$WORK/lmp_${n}_${nu}_warmup.screen" -var n "$nc" -var nu "$nu" \
                    -var warmup "$WARMUP" -var steps 0 -var seed "$SEED" -var mode save -var rst "$rst"); then
                log "LAMMPS warm-up failed: see $WORK/lmp_${n}_${nu}_warmup.screen"; rm -f "$rst"; continue
            fi
        fi
        for rep in $(seq 1 "$REPS"); do
            for th in $THREADS; do
                run_lammps "$nc" "$nu" "$th" "$rep"
                if [ "$HAVE_SC" = 1 ]; then run_shearcell "$n" "$nu" "$th" "$rep"; fi
            done
        done
    done
done

NOTE=""
if [ "$HAVE_SC" != 1 ]; then NOTE="NOTE: shearcell bench is not available yet ('shearcell bench --help' failed): LAMMPS column only."; fi
echo
echo "LAMMPS $LMP_VERSION ($LMP_BIN); parallel runs via: $(parallel_mode 2)"
python3 "$PY" summarise "$RUNS" "$OUT/results.csv" "$NOTE" "$CORES"
echo "results: $OUT/results.csv   every run: $RUNS   the cores' speeds: $CORES"

# ---------------------------------------------------------------- paired speed-ups
# The host's speed drifts over minutes (and one core at a time); runs minutes apart
# compare the host as much as the code. `shearcell bench --paired` takes turns at bursts
# of one and of T threads from one state, the order swapped every round, and of T
# one-thread copies at once: what the cores allowed in that round.
PAIRED_ROUNDS="${PAIRED_ROUNDS:-30}"
rm -f "$OUT/paired.csv"
paired_sizes=() paired_nus=() paired_threads=()
for n in $SIZES; do
    if [ "$n" -ge 4096 ] && cube_root "$n" >/dev/null; then paired_sizes+=("$n"); fi
done
for nu in $NUS; do
    if nu_fits "$nu"; then
        paired_nus+=("$nu")
    fi
done
for th in $THREADS; do
    if [ "$th" -gt 1 ]; then paired_threads+=("$th"); fi
done
commas() { local IFS=,; echo "$*"; }
if [ "$HAVE_SC" = 1 ] && [ "$PAIRED_ROUNDS" -gt 0 ]; then
    if [ ${#paired_sizes[@]} -eq 0 ] || [ ${#paired_nus[@]} -eq 0 ] || [ ${#paired_threads[@]} -eq 0 ]; then
        log "no paired timing: it needs a cube N >= 4096 in SIZES and a count above 1 in THREADS"
    else
        echo
        echo "shearcell, one thread against T threads in turns ($PAIRED_ROUNDS rounds per row):"
        settle
        json="$WORK/paired.json"
        if python3 "$PY" timed "$WORK/paired.rss" "$SHEARCELL" bench --paired --rounds "$PAIRED_ROUNDS" \
                --n "$(commas "${paired_sizes[@]}")" --nu "$(commas "${paired_nus[@]}")" \
                --threads "$(commas "${paired_threads[@]}")" "${SC_EXTRA[@]}" --json "$json" \
                2> "$WORK/paired.err"; then
            python3 "$PY" paired "$json" "$OUT/paired.csv"
            read -r _ _ steal < "$WORK/paired.rss"
            pct="$(python3 -c 'import sys; print(f"{100 * float(sys.argv[1]):.2f}")' "$steal")"
            echo "the host stole $pct % of all CPU time during these rounds (/proc/stat)"
            echo "paired: $OUT/paired.csv"
        else
            log "shearcell bench --paired failed: see $WORK/paired.err"
        fi
    fi
fi
exit
}
