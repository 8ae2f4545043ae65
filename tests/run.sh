#!/bin/sh
# Run Check suites; print a summary line; exit non-zero if any failed.
# usage: tests/run.sh BIN_DIR SUITE...
bindir=$1; shift
pass=0; fail=0
for t in "$@"; do
    if TW_BIN_DIR="$bindir" "$t"; then pass=$((pass + 1)); else fail=$((fail + 1)); echo "FAILED: $t"; fi
done
echo "suites: $pass passed, $fail failed"
[ "$fail" -eq 0 ]
