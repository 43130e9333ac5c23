#!/usr/bin/env bash
# The nightly job: run the scenarios and the campaign against tonight's build and
# keep JUnit (for the CI server) and the HTML reports under results/<night>/.
# Exit status: 0 all passed, 1 something failed, 2 bad input (a file or option).
#
#   CONTROLLER='./build/my-controller --can {can} --ultrasonic {ultrasonic} --baud {baud}' ./nightly.sh
#
# Without CONTROLLER the bench's reference controller runs, so this works as written.
set -uo pipefail
cd "$(dirname "$0")"

night=${NIGHT:-$(date -u +%Y-%m-%dT%H%M%SZ)}
out="results/$night"
mkdir -p "$out"
controller=()
if [ -n "${CONTROLLER:-}" ]; then
  controller=(--controller "$CONTROLLER")
fi

status=0
hilbench run scenarios "${controller[@]}" --clock lockstep \
  --out "$out/scenarios" --junit "$out/scenarios-junit.xml" || status=$?
hilbench campaign campaigns/nightly.toml "${controller[@]}" --no-progress \
  --out "$out/campaign" || { s=$?; [ "$s" -gt "$status" ] && status=$s; }

echo "nightly: results in $out (scenarios/report.html, campaign/campaign.html)"
exit "$status"
