#!/usr/bin/env bash
# How freed tensor memory is kept (VACM_MALLOC: `system`, glibc's own thresholds, against
# `retain`, the learner's default), measured side by side: `vacm bench --only end-to-end`
# under each setting in turn, ROUNDS times (alternating, so a machine that slows down
# meanwhile slows both), then each setting's median CPU ms per update, kernel share, minor
# page faults per update, peak resident MB and env steps/s, with retain's ratio to system.
# CPU time per update is the figure to read on a shared machine: time the hypervisor
# steals counts in wall time but not in CPU time.
#   scripts/bench_allocator.sh                       # SAC, 3000 env steps, 2 rounds
#   ROUNDS=3 STEPS=6000 MODEL=vacm scripts/bench_allocator.sh docs/experiments/DATE-allocator
# Writes each bench's JSON and the summary (summary.json) to OUT (default a temp folder).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
source scripts/env.sh
out=${1:-$(mktemp -d)}
mkdir -p "$out"
bin=${VACM_BIN:-target/release/vacm}
rounds=${ROUNDS:-2}
for round in $(seq 1 "$rounds"); do
  for setting in system retain; do
    echo "== round $round of $rounds: VACM_MALLOC=$setting"
    VACM_MALLOC=$setting "$bin" bench --only end-to-end --e2e-model "${MODEL:-sac}" \
      --e2e-steps "${STEPS:-3000}" --workers 1 --envs-per-worker 4 \
      --json "$out/$setting-$round.json" 2>"$out/$setting-$round.log" | grep -E "^ +[0-9]|learner process"
  done
done
.venv/bin/python - "$out" <<'EOF'
import json
import statistics
import sys
from pathlib import Path

out = Path(sys.argv[1])
keys = ["cpu_ms_per_update", "sys_share", "minor_faults_per_update", "max_rss_mb"]
summary = {}
for setting in ("system", "retain"):
    runs = [json.loads(p.read_text()) for p in sorted(out.glob(f"{setting}-*.json"))]
    figures = {k: statistics.median(r["e2e"][k] for r in runs) for k in keys}
    figures["env_steps_per_s"] = statistics.median(r["env_steps_per_s"] for r in runs)
    figures["runs"] = len(runs)
    summary[setting] = figures
summary["retain_over_system"] = {
    k: summary["retain"][k] / summary["system"][k] if summary["system"][k] else None
    for k in keys + ["env_steps_per_s"]
}
summary["cpu"] = runs[0]["cpu"]
summary["code_version"] = runs[0]["code_version"]
(out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
print(f"{'':24}{'system':>12}{'retain':>12}{'ratio':>8}")
for k in keys + ["env_steps_per_s"]:
    s, r, q = summary["system"][k], summary["retain"][k], summary["retain_over_system"][k]
    print(f"{k:24}{s:12.3f}{r:12.3f}{q:8.2f}")
print(f"medians of {summary['system']['runs']} runs each; written to {out}/summary.json")
EOF
