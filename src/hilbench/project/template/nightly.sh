#!/usr/bin/env bash
# The nightly job: run the scenarios and the campaign against tonight's build, compare
# each with the last good night (what got worse, how sure, how to reproduce it), and add
# the night to the history. Under results/<night>/: JUnit for the CI server, report.html,
# campaign.html and compare-*/compare.html; results/history/history.html draws every night.
#
#   CONTROLLER='./build/my-controller --can {can} --ultrasonic {ultrasonic} --baud {baud}' \
#   BUILD=my-controller-1.4.2 ./nightly.sh
#
# Without CONTROLLER the bench's reference controller runs, so this works as written.
# Exit status: with a good night to compare with, 0 nothing regressed and 1 something did
# (a case that already failed is not new); before the first good night, 0 all passed and
# 1 something failed; 2 bad input (a file or an option) in any step.
set -uo pipefail
cd "$(dirname "$0")"

night=${NIGHT:-$(date -u +%Y-%m-%dT%H%M%SZ)}
out="results/$night"
history="results/history.sqlite"
mkdir -p "$out"
controller=()
if [ -n "${CONTROLLER:-}" ]; then
  controller=(--controller "$CONTROLLER")
fi
build=()
if [ -n "${BUILD:-}" ]; then
  build=(--build "$BUILD")
fi

worst() {  # the status to exit with: bad input (2) wins, then failure (1)
  if [ "$1" -eq 2 ] || { [ "$1" -eq 1 ] && [ "$status" -ne 2 ]; }; then status=$1; fi
}

# The last good nights, looked up before tonight's are added.
last_good() {
  [ -f "$history" ] && hilbench history last-good --db "$history" --suite "$1"
}
base_scenarios=$(last_good scenarios) || base_scenarios=""
base_campaign=$(last_good campaign) || base_campaign=""

status=0
hilbench run scenarios "${controller[@]}" --clock lockstep \
  --out "$out/scenarios" --junit "$out/scenarios-junit.xml" || worst $?
hilbench campaign campaigns/nightly.toml "${controller[@]}" --no-progress \
  --out "$out/campaign" || worst $?

# With a good night to compare with, regressions decide the status, not known failures.
run_status=$status
compared=0
status=0
for suite in scenarios campaign; do
  base_var="base_$suite"
  base=${!base_var}
  [ -n "$base" ] || continue
  compared=1
  hilbench compare "$base" "$out/$suite" --history "$history" --out "$out/compare-$suite" \
    --junit "$out/compare-$suite-junit.xml" || worst $?
done
if [ "$compared" -eq 0 ]; then
  status=$run_status
elif [ "$run_status" -eq 2 ]; then
  status=2
fi

for suite in scenarios campaign; do
  if [ -d "$out/$suite" ]; then
    hilbench history add "$out/$suite" --db "$history" --suite "$suite" "${build[@]}" || worst $?
  fi
done
hilbench history show --db "$history" --out results/history || worst $?

echo "nightly: results in $out; history in results/history/history.html"
exit "$status"
