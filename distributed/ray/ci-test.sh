#!/usr/bin/env bash
# A real local Ray cluster, a head and a second node on the loopback address with one CPU each, renders a
# reference scene in 16 slices through the driver while one worker process is killed in the middle of a task;
# the merged image must be the single-process render's, bit for bit.
#
#   distributed/ray/ci-test.sh [CAUSTIC]      (default: target/tests/caustic, then target/release/caustic)
set -euo pipefail
cd "$(dirname "$0")/../.."
caustic=${1:-}
if [ -z "$caustic" ]; then
    for c in target/tests/caustic target/release/caustic; do
        if [ -x "$c" ]; then caustic=$c; break; fi
    done
fi
[ -x "${caustic:-}" ] || { echo "error: no caustic binary; build one or name it" >&2; exit 1; }
caustic=$(realpath "$caustic")

sudo=""; [ "$(id -u)" -ne 0 ] && sudo="sudo"
if ! command -v pgrep >/dev/null || ! command -v ps >/dev/null; then
    $sudo apt-get install -y procps || { $sudo apt-get update -qq && $sudo apt-get install -y procps; }
fi

venv=${RAY_VENV:-target/ray-venv}
if [ ! -x "$venv/bin/python" ]; then
    if ! python3 -m venv "$venv" 2>/dev/null; then
        $sudo apt-get install -y python3-venv || { $sudo apt-get update -qq && $sudo apt-get install -y python3-venv; }
        python3 -m venv "$venv"
    fi
fi
"$venv/bin/pip" install --quiet --disable-pip-version-check -r distributed/ray/requirements.txt
ray=$venv/bin/ray

work=$(mktemp -d)
export RAY_USAGE_STATS_ENABLED=0
# Ray authenticates its nodes and drivers with a shared token.
export RAY_AUTH_TOKEN_PATH=$work/ray-token
"$venv/bin/python" -c 'import secrets; print(secrets.token_hex(32))' > "$RAY_AUTH_TOKEN_PATH"
chmod 600 "$RAY_AUTH_TOKEN_PATH"
port=${RAY_PORT:-6391}
cleanup() {
    "$ray" stop --force >/dev/null 2>&1 || true
    rm -rf "$work"
}
trap cleanup EXIT

"$ray" start --head --num-cpus=1 --node-ip-address=127.0.0.1 --port="$port" --include-dashboard=false --disable-usage-stats >"$work/head.log" 2>&1
"$ray" start --address="127.0.0.1:$port" --num-cpus=1 --node-ip-address=127.0.0.1 >"$work/node.log" 2>&1
for _ in $(seq 1 60); do
    nodes=$("$ray" status --address="127.0.0.1:$port" 2>/dev/null | grep -c '^ 1 node_' || true)
    [ "$nodes" -ge 2 ] && break
    sleep 1
done
[ "${nodes:-0}" -ge 2 ] || { echo "error: the second Ray node did not join" >&2; cat "$work"/*.log >&2; exit 1; }
echo "== Ray cluster of $nodes nodes on 127.0.0.1:$port"

scene=scenes/cornell-area/scene.toml
options=(--resolution 96x96 --photons 400k --seed 1)

# Waits for a slice's renderer, lets it render a moment, and kills the Ray worker process that runs it.
(
    for _ in $(seq 1 1200); do
        pid=$(pgrep -f -- '--checkpoint [^ ]*caustic-slice-' | head -n 1 || true)
        if [ -n "$pid" ]; then
            sleep 0.3
            worker=$(ps -o ppid= -p "$pid" | tr -d ' ')
            if [ -n "$worker" ] && kill -9 "$worker" 2>/dev/null; then
                echo "== killed Ray worker $worker in the middle of its slice (renderer $pid)"
                # The renderer dies with its worker rather than render on as an orphan.
                for _ in $(seq 1 100); do
                    kill -0 "$pid" 2>/dev/null || { echo "$worker" >"$work/killed"; exit 0; }
                    sleep 0.05
                done
                echo "error: the renderer $pid outlived its killed worker" >&2
                exit 1
            fi
        fi
        sleep 0.05
    done
) &
killer=$!

"$venv/bin/python" distributed/ray/caustic_ray.py "$scene" --passes 32 --slices 16 -o "$work/ray.exr" \
    --address "127.0.0.1:$port" --caustic "$caustic" --work "$work/parts" --merge-every 2 -- "${options[@]}"
wait "$killer" || true
[ -s "$work/killed" ] || { echo "error: no worker was killed and its renderer stopped: the test did not test a retry" >&2; exit 1; }
[ "$(ls "$work/parts" | wc -l)" -eq 16 ] || { echo "error: not 16 slices" >&2; exit 1; }

"$caustic" render "$scene" --integrator pppm --passes 32 "${options[@]}" -o "$work/single.exr" --quiet
if cmp "$work/ray.exr" "$work/single.exr"; then
    echo "== the merged image of 16 slices is the single-process render's, bit for bit"
else
    echo "error: the merged image differs from the single-process render" >&2
    exit 1
fi
