#!/usr/bin/env bash
# The language-model agents against a real OpenAI-compatible server on this
# machine: llama-cpp-python serving SmolLM2-135M (scripts/llm-server.sh; the
# first run builds it, about 10 minutes). Runs the risk and evaluation agents
# in hybrid on every fixture through the same client code as any endpoint,
# prints what each call returned (accepted, repaired, fallen back) with
# tokens and latency, runs the opt-in live test, then `mars-lab compare`.
#
#   scripts/llm-check.sh [PORT [PHOTOS...]]   (port default 8091; photos are added to the comparison)
set -euo pipefail
cd "$(dirname "$0")/.."
PORT="${1:-8091}"
shift || true
URL="http://127.0.0.1:$PORT/v1"
OUT="${MARS_LLM_CHECK_OUT:-target/llm-check}"
mkdir -p "$OUT"
scripts/llm-server.sh setup
./scripts/setup-models.sh
cargo build --release --locked -p mars-server -p mars-lab

if ! curl -sf "$URL/models" >/dev/null 2>&1; then
  scripts/llm-server.sh serve "$PORT" >"$OUT/server.log" 2>&1 &
  SERVER=$!
  trap 'kill $SERVER 2>/dev/null || true' EXIT
  for _ in $(seq 1 120); do
    curl -sf "$URL/models" >/dev/null 2>&1 && break
    kill -0 "$SERVER" 2>/dev/null || { cat "$OUT/server.log"; exit 1; }
    sleep 1
  done
fi
curl -sf "$URL/models" >/dev/null || { echo "llm-check: the server did not start" >&2; exit 1; }

FIXTURES=()
for f in tests/fixtures/*.json; do
  case "$f" in *.expected.json) ;; *) FIXTURES+=("$f") ;; esac
done
for f in "${FIXTURES[@]}"; do
  name=$(basename "$f" .json)
  ./target/release/mars analyze "$f" --risk-agent hybrid --evaluation-agent hybrid \
    --llm-url "$URL" --llm-model smollm2-135m --llm-timeout-s 120 >"$OUT/$name.report.json"
done
python3 - "$OUT" <<'PY'
import glob, json, statistics, sys
rows, lat = [], {"risk": [], "evaluation": []}
steps = {"risk": [0, 0, 0], "evaluation": [0, 0, 0]}  # steps, accepted first time, accepted after repair
for p in sorted(glob.glob(f"{sys.argv[1]}/*.report.json")):
    r = json.load(open(p))
    calls = r.get("model_calls", [])
    for agent in ("risk", "evaluation"):
        mine = [c for c in calls if c["agent"] == agent]
        answered = [c for c in mine if not c["outcome"].startswith("error")]
        lat[agent] += [c["latency_ms"] for c in answered]
        # A step is one agent call of the loop: it ends accepted or falls back.
        run = []
        for c in mine:
            run.append(c)
            if c["outcome"] == "accepted":
                steps[agent][0] += 1
                repaired = any(x["outcome"].startswith("repair") for x in run)
                steps[agent][2 if repaired else 1] += 1
                run = []
        steps[agent][0] += sum(1 for f in r["fallbacks"] if f.startswith(agent))
    rows.append((p.split("/")[-1].replace(".report.json", ""), len(calls),
                 sum(c["outcome"] == "accepted" for c in calls),
                 sum(c["outcome"].startswith("repair") for c in calls), len(r["fallbacks"])))
print("| fixture | calls | accepted | repair requests | fallbacks |")
print("|---|---|---|---|---|")
for row in rows:
    print("| %s | %d | %d | %d | %d |" % row)
for agent in ("risk", "evaluation"):
    n, first, repaired = steps[agent]
    l = lat[agent]
    print(f"{agent}: {n} steps, {first} accepted at once, {repaired} after repair, {n - first - repaired} fell back; "
          f"latency per answer median {statistics.median(l)/1000:.1f} s, max {max(l)/1000:.1f} s" if l else f"{agent}: no answers")
PY
MARS_LLM_LIVE_URL="$URL" cargo test --release --locked -p mars-server --test llm_live
./target/release/mars-lab compare "${FIXTURES[@]}" "$@" --llm-url "$URL" --llm-model smollm2-135m --llm-timeout-s 120
