#!/usr/bin/env bash
# Issue #18's "a rack imported at run time is served within 2 s of daemon
# start": imports `lhgd rack example`'s wall board, starts the daemon on it
# (rack-general model, the paper's five racks, every known mug) five times and
# prints the time from start to the `ready` log line, then asks the imported
# rack for "the blue hook" once and prints the answer.
# Needs: cargo build --release -p lhgd -p lhgd-daemon && cargo build --release -p lhgd-client --example hang_mug
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkdir -p "$work/out"
target/release/lhgd rack example --out "$work" >/dev/null
target/release/lhgd rack import "$work/my_rack.obj" --up y --hooks "$work/my_rack.hooks.json" \
    --out "$work/out" --id my_rack >/dev/null
service="lhgd/ready-bench-$$"
cat > "$work/racks.toml" <<TOML
service = "$service"
assets = "$root/assets"
weights = "$root/assets/weights/lhgd_racks"
threads = 0
racks = ["rack_length", "rack_height", "rack_tilt", "rack_section", "rack_curve", "$work/out/my_rack.json"]
known_mugs = ["*"]
TOML
for i in 1 2 3 4 5; do
    start=$(date +%s.%N)
    target/release/lhgd-daemon --config "$work/racks.toml" 2> "$work/d$i.err" &
    pid=$!
    # The `ready` line itself (INFO … ready service=…), bounded to 60 s.
    for _ in $(seq 3000); do
        grep -q ' INFO ready ' "$work/d$i.err" && break
        kill -0 $pid 2>/dev/null || { cat "$work/d$i.err"; exit 1; }
        sleep 0.02
    done
    grep -q ' INFO ready ' "$work/d$i.err" || { echo "no ready line in 60 s"; kill $pid; exit 1; }
    end=$(date +%s.%N)
    printf 'start %d: %.2f s to ready (%s)\n' "$i" "$(echo "$end - $start" | bc)" \
        "$(grep -o 'load_ms=[0-9]*' "$work/d$i.err")"
    if [ "$i" = 1 ]; then
        target/release/examples/hang_mug --service "$service" --rack my_rack \
            --instruction "place the mug on the blue rack" --cycles 1 | head -2
    fi
    kill -INT $pid
    wait $pid || true
done
