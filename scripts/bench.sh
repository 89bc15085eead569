#!/usr/bin/env bash
# Runs every criterion benchmark of the workspace and refreshes the benchmark table of
# docs/performance.md (the block between the `<!-- bench:begin -->` and `<!-- bench:end -->`
# lines). Without those markers the table is printed instead.
#
#   scripts/bench.sh                 # full criterion runs (several minutes on 2 cores)
#   scripts/bench.sh --quick         # any arguments go to every benchmark binary (criterion's)
#
# BENCH_SKIP_RUN=1 only rebuilds the table from the estimates of the last runs.
#
# Needs: cargo, jq. The figures are criterion's estimates (target/criterion/<id>/new/
# estimates.json) of this run, on this machine, which the table names.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
command -v jq >/dev/null || { echo "bench.sh: jq is required (apt-get install jq)" >&2; exit 1; }

# package, bench target: every benchmark of the workspace.
benches=(
  "planner-svc planner"
  "tita-ipc ipc"
  "sim-svc step"
  "piper-can arm_period"
  "tita-ros handoff"
  "robot-bridge period"
)
if [[ "${BENCH_SKIP_RUN:-0}" != 1 ]]; then
  for b in "${benches[@]}"; do
    read -r package target <<<"$b"
    echo "== cargo bench -p $package --bench $target" >&2
    cargo bench -p "$package" --bench "$target" -- "$@"
  done
fi

target_dir="$(cargo metadata --format-version 1 --no-deps | jq -r .target_directory)"
criterion_dir="$target_dir/criterion"

# criterion id | what it measures
rows=(
  "kinematics/evaluate|EE kinematics: position, Jacobian, J̇q̇ (eq. 1-3)"
  "qp/build_hard|QP build: direction bounds + hard problem"
  "qp/solve_hard|QP solve: Clarabel, hard problem (7 variables, 16 rows)"
  "qp/solve_hard_active_set|QP solve: dense active set, same problem"
  "planner/cycle|planner full cycle (paper reach)"
  "ipc/roundtrip_wait|IPC round trip, event wake-ups (two threads)"
  "ipc/roundtrip_busy_poll|IPC round trip, busy polling (two threads)"
  "step/standing|sim step, standing (physics + onboard control)"
  "step/driving|sim step, driving and turning, arm moving"
  "parts/sense|sim part: reading the bodies into the measurement"
  "parts/control|sim part: onboard controllers"
  "arm/period|arm: one period of the state machine (decode the period's feedback, plan the frames)"
  "arm/decode_frame|arm: decode one feedback frame"
  "arm/encode_targets|arm: encode the three joint-target frames"
  "handoff/client_feedback|base link: the newest feedback snapshot, copied out (DDS threads running)"
  "handoff/client_command|base link: hand a command to the DDS thread"
  "handoff/robot_set_feedback|emulated base: hand the feedback to the DDS thread"
  "handoff/robot_active_command|emulated base: the command in force"
  "bridge/period|bridge: one period (offer + advance + fill_state, in-memory bus)"
  "bridge/assemble|bridge: the state assembly (legs and arm kinematics)"
)

# ns -> "123 ns" / "1.23 µs" / "12.3 µs" / "1.23 ms": three significant digits or more
fmt() {
  awk -v ns="$1" 'BEGIN {
    if (ns < 1000) printf "%.0f ns", ns;
    else if (ns < 1e4) printf "%.2f µs", ns / 1e3;
    else if (ns < 1e6) printf "%.1f µs", ns / 1e3;
    else printf "%.2f ms", ns / 1e6 }'
}

cpu_model="$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ *//')"
table="$(mktemp)"
trap 'rm -f "$table"' EXIT
{
  echo "Machine: $(nproc) CPUs, ${cpu_model:-unknown CPU}, $(uname -sr), $(rustc --version | cut -d' ' -f1-2);"
  echo "measured $(date -u +%Y-%m-%d) with criterion by \`scripts/bench.sh\`."
  echo
  echo "| benchmark | what | median | mean (95 % CI) |"
  echo "|---|---|---|---|"
  for r in "${rows[@]}"; do
    id="${r%%|*}"
    what="${r#*|}"
    f="$criterion_dir/$id/new/estimates.json"
    if [[ -f "$f" ]]; then
      median="$(jq -r .median.point_estimate "$f")"
      mean="$(jq -r .mean.point_estimate "$f")"
      lo="$(jq -r .mean.confidence_interval.lower_bound "$f")"
      hi="$(jq -r .mean.confidence_interval.upper_bound "$f")"
      echo "| \`$id\` | $what | $(fmt "$median") | $(fmt "$mean") ($(fmt "$lo") – $(fmt "$hi")) |"
    else
      echo "| \`$id\` | $what | not run | |"
    fi
  done
} >"$table"

# BENCH_DOC: another file to update (to try the script without touching the document).
readme="${BENCH_DOC:-$root/docs/performance.md}"
begin='<!-- bench:begin -->'
end='<!-- bench:end -->'
if grep -qxF "$begin" "$readme" && grep -qxF "$end" "$readme"; then
  updated="$(mktemp)"
  awk -v begin="$begin" -v end="$end" -v table="$table" '
    $0 == begin { print; while ((getline line < table) > 0) print line; skip = 1; next }
    $0 == end   { skip = 0 }
    !skip       { print }
  ' "$readme" >"$updated"
  # Rewrite in place (keeps README.md's permissions and links).
  cat "$updated" >"$readme"
  rm -f "$updated"
  echo "bench.sh: performance table of $readme updated" >&2
else
  echo "bench.sh: no $begin / $end lines in $readme; the table:" >&2
  cat "$table"
fi
