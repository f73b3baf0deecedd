#!/usr/bin/env bash
# Runs a fuzz target (its command line as given) with MAGLEV_FUZZ_PLANT=1 and succeeds only when
# it found the planted bug: it failed, with AddressSanitizer's report of the planted read past a
# buffer (fuzz_common.h). A fuzzer that ends without finding it, or fails otherwise, fails this.
set -uo pipefail
log=$(mktemp)
trap 'rm -f "$log"' EXIT
"$@" >"$log" 2>&1
rc=$?
if [[ $rc -ne 0 ]] && grep -q "planted bug reached" "$log" && grep -q "heap-buffer-overflow" "$log"; then
  grep -E "planted bug reached|heap-buffer-overflow|stat::number_of_executed_units|Done [0-9]+ runs|#[0-9]+" "$log" | tail -4
  echo "the planted bug was found (exit $rc)"
  exit 0
fi
tail -40 "$log"
echo "the fuzzer did not find the planted bug (exit $rc)" >&2
exit 1
