#!/usr/bin/env bash
# The house rules (docs/design.md#workspace): no import circles between the files of a crate,
# no file in a crate's src/ over 600 lines unless excused with its reason, no citation of files
# outside the repository, no doc link to a missing file. Reads the source text only (scripts/lib/structure.py).
set -euo pipefail
cd "$(dirname "$0")/../.."
exec python3 scripts/lib/structure.py .
