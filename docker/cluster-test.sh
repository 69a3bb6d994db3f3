#!/usr/bin/env bash
# The containers under real faults. Builds the images from host binaries on the local base
# (docker/local-base.sh), starts the compose cluster with three workers, submits a small
# lift-corner fit from the host and, while it runs, kills one worker, pauses another,
# partitions the third from the network and restarts the coordinator. The job must then
# finish with exactly the result an in-process `clothfit fit` gives (deterministic mode):
# nothing was lost or counted twice.
#
#   docker/cluster-test.sh
#
# Without a Docker engine it is skipped, unless CLOTHFIT_REQUIRE_DOCKER=1 (CI sets it), when
# that is an error.
set -euo pipefail
cd "$(dirname "$0")/.."

started=$SECONDS
log() { printf '[cluster-test %4ds] %s\n' "$((SECONDS - started))" "$*" >&2; }
fail() {
    log "FAILED: $*"
    exit 1
}

if ! command -v docker >/dev/null 2>&1 || ! docker info >/dev/null 2>&1; then
    if [ -n "${CLOTHFIT_REQUIRE_DOCKER:-}" ]; then
        fail "no usable Docker engine (\`docker info\` fails), and CLOTHFIT_REQUIRE_DOCKER is set"
    fi
    log "skipped: no usable Docker engine (set CLOTHFIT_REQUIRE_DOCKER=1 to make this an error)"
    exit 0
fi
if command -v docker-compose >/dev/null 2>&1; then
    compose_cmd=(docker-compose)
elif docker compose version >/dev/null 2>&1; then
    compose_cmd=(docker compose)
else
    fail "neither docker-compose nor \`docker compose\` is installed"
fi
command -v python3 >/dev/null 2>&1 || fail "python3 is needed to compare the results"

project="clothfit-test-$$"
work="$(mktemp -d "${TMPDIR:-/tmp}/clothfit-cluster-test.XXXXXX")"
compose() { "${compose_cmd[@]}" -p "$project" -f docker/compose.yaml "$@"; }

cleanup() {
    local status=$?
    if [ "$status" -ne 0 ]; then
        log "logs of the cluster (last 40 lines each):"
        compose logs --no-color --tail 40 >&2 || true
        [ -f "$work/watch.log" ] && { echo "--- clothfit watch:" >&2; tail -n 20 "$work/watch.log" >&2; }
    fi
    # A paused container cannot be removed: unpause everything first.
    for c in $(compose ps -q 2>/dev/null); do docker unpause "$c" >/dev/null 2>&1 || true; done
    compose down --volumes --remove-orphans --timeout 5 >/dev/null 2>&1 || true
    rm -rf "$work"
    log "cleaned up"
    exit "$status"
}
trap cleanup EXIT

# ---- host binaries, staged (stripped) for the prebuilt images ----
# The binaries `cargo test --workspace` builds (test profile, optimised; the coordinator's and
# the worker's for their integration tests): after scripts/test.sh this compiles nothing. A plain `cargo build`
# would resolve features without the dev-dependencies and compile the workspace again.
log "building clothfit, clothfit-coordinator and clothfit-worker (cargo test --no-run)"
cargo test --workspace --locked --no-run >"$work/cargo.log" 2>&1 || { tail -n 30 "$work/cargo.log" >&2; fail "cargo test --no-run"; }
bin_dir="target/debug"
stage() { # stage BINARY DIR
    install -D -m 0755 "$bin_dir/$1" "docker/dist/$2/$1"
    if command -v strip >/dev/null 2>&1; then strip "docker/dist/$2/$1"; fi
}
stage clothfit-coordinator coordinator
stage clothfit-worker worker
# The host's front end submits and fetches the job, and makes the reference fit.
clothfit="$bin_dir/clothfit"

# ---- images ----
docker/local-base.sh
export CLOTHFIT_BASE="clothfit-base:bookworm" CLOTHFIT_TARGET="prebuilt" CLOTHFIT_TAG="cluster-test"
log "building the images"
compose build >"$work/build.log" 2>&1 || { tail -n 30 "$work/build.log" >&2; fail "docker-compose build"; }
for image in clothfit-coordinator clothfit-worker; do
    size="$(docker image inspect --format '{{.Size}}' "$image:$CLOTHFIT_TAG")"
    log "image $image:$CLOTHFIT_TAG: $((size / 1000000)) MB"
done

# ---- the scene and the in-process reference fit ----
frames="${CLOTHFIT_TEST_FRAMES:-40}"
evaluations="${CLOTHFIT_TEST_EVALUATIONS:-24}"
fit_options=(--max-evaluations "$evaluations")
RUST_LOG=warn "$clothfit" synth --out "$work/scene" --resolution 8 --frames "$frames" --size 160,120 \
    --no-images >/dev/null
log "reference: clothfit fit (in process, 2 threads)"
reference_started=$SECONDS
RUST_LOG=warn "$clothfit" fit "$work/scene" --out "$work/local" --threads 2 "${fit_options[@]}" \
    >"$work/local.log" 2>&1 || { cat "$work/local.log" >&2; fail "clothfit fit"; }
log "reference took $((SECONDS - reference_started)) s"

# ---- the cluster: short timeouts so faults are noticed quickly ----
port="$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')"
export CLOTHFIT_PORT="$port" CLOTHFIT_HEARTBEAT_MS=250 CLOTHFIT_WORKER_TIMEOUT_MS=2000 \
    CLOTHFIT_EVAL_DEADLINE_S="${CLOTHFIT_TEST_DEADLINE_S:-30}" CLOTHFIT_THREADS=1
url="http://127.0.0.1:$port"
log "starting the cluster ($project, coordinator on port $port, 3 workers)"
compose up -d --scale worker=3 >"$work/up.log" 2>&1 || { cat "$work/up.log" >&2; fail "docker-compose up"; }
coordinator="$(compose ps -q coordinator)"
mapfile -t workers < <(compose ps -q worker)
[ "${#workers[@]}" -eq 3 ] || fail "expected 3 workers, found ${#workers[@]}"
network="$(docker inspect --format '{{range $k, $v := .NetworkSettings.Networks}}{{$k}}{{end}}' "${workers[2]}")"

health() { docker inspect --format '{{if .State.Health}}{{.State.Health.Status}}{{else}}none{{end}}' "$1"; }
wait_healthy() { # wait_healthy CONTAINER...
    local deadline=$((SECONDS + 90)) c
    for c in "$@"; do
        until [ "$(health "$c")" = healthy ]; do
            [ "$SECONDS" -lt "$deadline" ] || fail "container $c is $(health "$c"), not healthy"
            sleep 1
        done
    done
}
wait_healthy "$coordinator" "${workers[@]}"
registered() { docker logs "$coordinator" 2>&1 | grep -c "worker registered" || true; }
until [ "$(registered)" -ge 3 ]; do
    [ "$((SECONDS - started))" -lt 900 ] || fail "the workers did not register"
    sleep 1
done
log "cluster healthy, 3 workers registered"

# ---- the job, and the faults while it runs ----
job="$("$clothfit" submit "$work/scene" --coordinator "$url" --name cluster-test "${fit_options[@]}")"
log "submitted job $job"
"$clothfit" watch "$job" --coordinator "$url" >"$work/watch.log" 2>&1 &
watch_pid=$!

job_line() { "$clothfit" jobs --coordinator "$url" 2>/dev/null | awk -v id="$job" '$1 == id'; }
# Fails unless the job is still running: a fault after the end would prove nothing.
still_running() {
    local line
    line="$(job_line)"
    case "$(awk '{print $2}' <<<"$line")" in
        queued | running) log "job: $line" ;;
        *) fail "the job was no longer running before $1: ${line:-unreachable}" ;;
    esac
}
# Wait for the first evaluations to come back (the jobs line reads `ID state N/M …`).
until job_line | awk '{split($3, e, "/"); if (e[1] >= 1) ok = 1} END {exit !ok}'; do
    [ "$((SECONDS - started))" -lt 900 ] || fail "the job made no progress"
    sleep 0.5
done

still_running "the kill"
docker kill "${workers[0]}" >/dev/null
log "fault: killed worker ${workers[0]:0:12}"
sleep 5

still_running "the pause"
# The cgroup freezer can time out under load ("unable to freeze"): retry, then stop the
# process with SIGSTOP instead, which hangs it the same way.
paused_by=pause
for attempt in 1 2 3 4 5; do
    docker pause "${workers[1]}" >/dev/null && break
    [ "$attempt" -lt 5 ] || { paused_by=signal; docker kill --signal STOP "${workers[1]}" >/dev/null; }
    sleep 1
done
log "fault: paused worker ${workers[1]:0:12} (hung, by $paused_by)"
sleep 5

still_running "the partition"
docker network disconnect "$network" "${workers[2]}"
log "fault: disconnected worker ${workers[2]:0:12} from $network"
sleep 5
docker network connect --alias worker "$network" "${workers[2]}"
if [ "$paused_by" = pause ]; then
    docker unpause "${workers[1]}" >/dev/null
else
    docker kill --signal CONT "${workers[1]}" >/dev/null
fi
log "healed: reconnected ${workers[2]:0:12}, unpaused ${workers[1]:0:12}"
sleep 5

still_running "the coordinator restart"
# A one-second grace: a longer one lets a nearly finished job end before the restart.
docker restart --time 1 "$coordinator" >/dev/null
log "fault: restarted the coordinator"

# ---- the job completes, with the local fit's result ----
wait "$watch_pid" || { cat "$work/watch.log" >&2; fail "clothfit watch"; }
log "job finished: $(tail -n 1 "$work/watch.log")"
"$clothfit" result "$job" --coordinator "$url" --out "$work/cluster" >"$work/result.log" 2>&1 ||
    { cat "$work/result.log" >&2; fail "clothfit result"; }

coordinator_log="$(docker logs "$coordinator" 2>&1)"
dropped="$(grep -c "dropping worker" <<<"$coordinator_log" || true)"
[ "$dropped" -ge 3 ] || fail "the coordinator dropped $dropped workers, expected the 3 faulty ones"
grep -q "resuming job from its checkpoint" <<<"$coordinator_log" ||
    fail "the restarted coordinator did not resume the job"
log "the coordinator dropped $dropped workers and resumed the job after its restart"

python3 - "$work/local/result.json" "$work/cluster/result.json" <<'EOF'
import json, sys

local, cluster = (json.load(open(p)) for p in sys.argv[1:3])
# Everything the fit decided; wall time and worker count legitimately differ.
keys = ["fabric", "initial_pose", "frames", "total_error", "evaluations"]
different = [k for k in keys if local.get(k) != cluster.get(k)]
if different:
    for k in different:
        print(f"{k}:\n  local   {json.dumps(local.get(k))[:400]}\n  cluster {json.dumps(cluster.get(k))[:400]}", file=sys.stderr)
    sys.exit("the cluster's result differs from the local fit's")
print(f"results identical: fabric {local['fabric']}, total error {local['total_error']!r}, "
      f"{len(local['frames'])} frames, {local['evaluations']} evaluations", file=sys.stderr)
EOF
log "passed"
