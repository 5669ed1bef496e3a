#!/usr/bin/env bash
# The replay logs read by a reader nobody here wrote (python mcap): the regression corpus
# (tests/replay-corpus/, docs/replay.md) holds the inputs and keyframes channels, one inputs
# record per state sample, and the run's config as metadata, attachment and in every keyframe.
set -euo pipefail
cd "$(dirname "$0")/../.."
python3 scripts/lib/replay_log_check.py tests/replay-corpus/*.mcap
