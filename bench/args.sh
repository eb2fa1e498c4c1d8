# The arguments the bench scripts share, sourced by bench/*/run.sh:
#
#   source "$(dirname "${BASH_SOURCE[0]}")/../args.sh"
#   bench_args "$@"
#
# takes `--out DIR` (default: the script's folder) and `-h`/`--help` (prints the
# script's header comment), and sets HERE (the script's folder), ROOT (the
# repository), OUT (absolute, created) and WORK ("$OUT/work", created).
bench_args() {
    local script="${BASH_SOURCE[1]}"
    HERE="$(cd "$(dirname "$script")" && pwd)"
    ROOT="$(cd "$HERE/../.." && pwd)"
    OUT="$HERE"
    while [ $# -gt 0 ]; do
        case "$1" in
            --out) OUT="$2"; shift 2 ;;
            --out=*) OUT="${1#--out=}"; shift ;;
            -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$script"; exit 0 ;;
            *) echo "$(basename "$script"): unknown argument: $1" >&2; exit 2 ;;
        esac
    done
    mkdir -p "$OUT/work"
    OUT="$(cd "$OUT" && pwd)"
    WORK="$OUT/work"
}
