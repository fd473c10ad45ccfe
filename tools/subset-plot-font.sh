#!/usr/bin/env bash
# Remakes crates/actemu-plot/fonts/DejaVuSans-subset.ttf, the font the plots
# embed (no system fontconfig at run time): DejaVu Sans (Debian's
# fonts-dejavu-core) cut to the characters plot labels use. Needs fontTools
# (pip install fonttools==4.55.3).
set -euo pipefail
cd "$(dirname "$0")/.."
pyftsubset /usr/share/fonts/truetype/dejavu/DejaVuSans.ttf \
  --unicodes="U+0020-007E,U+00A0-00FF,U+0300-0308,U+0391-03C9,U+2013-2014,U+2022,U+2026,U+2070-209F,U+2190-2193,U+2212,U+2219,U+221A,U+221E,U+2248,U+2264-2265,U+2220,U+2032,U+25CB,U+00B0,U+00B1,U+00B7" \
  --layout-features='' --no-hinting --drop-tables+=GSUB,GPOS,GDEF,kern \
  --output-file=crates/actemu-plot/fonts/DejaVuSans-subset.ttf
