#!/usr/bin/env bash
# Runs actemu's fuzz targets one after the other, one libFuzzer process at
# a time (the machine has 2 cores; without -jobs libFuzzer fuzzes in this
# one process, which is what -jobs=1 -workers=1 would do in a child), each for RUNS inputs or MAX_TIME
# seconds, whichever ends first, then minimizes its corpus with
# `cargo fuzz cmin` into fuzz/corpus/<target>/ (committed).
#
#   fuzz/run.sh                 # every target, 1 M inputs each
#   RUNS=100000 fuzz/run.sh cdr # one target, fewer inputs
#
# Per target, fuzz/logs/<target>.log keeps libFuzzer's output and
# fuzz/logs/<target>.stats its final counts (execs, time, exec/s, cov, ft,
# corpus, peak RSS) for RESULTS.md. A crash stops that target (libFuzzer
# writes the input to fuzz/artifacts/<target>/) and the script goes on
# with the next; its exit code is 1 if any target crashed.
set -uo pipefail
cd "$(dirname "$0")"
RUNS=${RUNS:-1000000}
MAX_TIME=${MAX_TIME:-1500}
ALL=(inp rig profile mcap can_wire dronecan_rx shm_payload cdr)
TARGETS=("$@")
[ ${#TARGETS[@]} -eq 0 ] && TARGETS=("${ALL[@]}")
mkdir -p logs corpus-work
cargo +nightly fuzz build --debug-assertions || exit 1
status=0
for t in "${TARGETS[@]}"; do
    mkdir -p "corpus-work/$t" "corpus/$t" "seeds/$t"
    start=$(date +%s)
    # Inputs found go to corpus-work/<t>; the committed corpus and the
    # seeds are read only. -rss_limit_mb / -malloc_limit_mb make an
    # allocation bomb (a length field believed) a crash, not a swap storm.
    cargo +nightly fuzz run --debug-assertions "$t" "corpus-work/$t" "corpus/$t" "seeds/$t" -- \
        -runs="$RUNS" -max_total_time="$MAX_TIME" -rss_limit_mb=2048 -malloc_limit_mb=1024 \
        -timeout=10 -print_final_stats=1 >"logs/$t.log" 2>&1
    rc=$?
    end=$(date +%s)
    execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "logs/$t.log" | grep -o '[0-9]*$' | tail -1)
    eps=$(grep -o 'stat::average_exec_per_sec: *[0-9]*' "logs/$t.log" | grep -o '[0-9]*$' | tail -1)
    rss=$(grep -o 'stat::peak_rss_mb: *[0-9]*' "logs/$t.log" | grep -o '[0-9]*$' | tail -1)
    last=$(grep -E '^#[0-9]+' "logs/$t.log" | tail -1)
    cov=$(sed -n 's/.*cov: \([0-9]*\).*/\1/p' <<<"$last")
    ft=$(sed -n 's/.*ft: \([0-9]*\).*/\1/p' <<<"$last")
    crashed=0
    grep -qE '^==[0-9]+== ERROR|panicked at|deadly signal|out-of-memory|timeout after' "logs/$t.log" && crashed=1
    [ $rc -ne 0 ] && crashed=1
    [ $crashed -ne 0 ] && status=1
    # Minimize: the committed corpus, the seeds and what this run found,
    # merged and reduced to the inputs that keep the coverage.
    if [ $crashed -eq 0 ]; then
        cp -n "corpus-work/$t"/* "seeds/$t"/* "corpus/$t"/ 2>/dev/null
        cargo +nightly fuzz cmin --debug-assertions "$t" "corpus/$t" >"logs/$t.cmin.log" 2>&1
    fi
    files=$(ls "corpus/$t" | wc -l)
    bytes=$(du -sb "corpus/$t" | cut -f1)
    printf 'target=%s execs=%s secs=%s exec_s=%s cov=%s ft=%s corpus_files=%s corpus_bytes=%s peak_rss_mb=%s crashed=%s\n' \
        "$t" "${execs:-?}" "$((end - start))" "${eps:-?}" "${cov:-?}" "${ft:-?}" "$files" "$bytes" "${rss:-?}" "$crashed" \
        | tee "logs/$t.stats"
done
exit $status
