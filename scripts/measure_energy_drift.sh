#!/usr/bin/env bash
# The long form of EnergyDrift.ThirtyPlateletsInStacksAndAtRandom (tests/test_energy_drift.cpp): 30 platelets,
# undamped, STEPS steps at the automatic step and 2 x STEPS at half of it, one thread, niced. CI runs 2000 steps;
# the figures measured with this script are in docs/TESTING.md. Usage: bash scripts/measure_energy_drift.sh [STEPS] [BUILD]
set -euo pipefail
steps="${1:-100000}"
build="${2:-build}"
CLAYDEM_DRIFT_STEPS="$steps" nice -n 10 "$build/tests/claydem_tests" --gtest_filter='EnergyDrift.ThirtyPlateletsInStacksAndAtRandom'
