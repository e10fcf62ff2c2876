#!/bin/sh
# Renders a report.html in headless Chromium, as a browser would show it, to a PNG.
#
#   apt-get install chromium        # Debian's; any Chromium or Chrome will do
#   scripts/render-report.sh runs/case-a/report.html /tmp/case-a-report.png [HEIGHT]
#
# HEIGHT (pixels, default 16000) is how much of the page is drawn: headless Chromium
# draws its window, not the page, and a run report with its plots is some 10 000 px tall.
#
# The page needs no network (its images are inlined), so the render shows exactly what a
# user opening the file sees. Exits non-zero if the browser fails or writes no image.
set -eu
page=$(realpath "$1")
out=${2:-report.png}
height=${3:-16000}
case $height in '' | *[!0-9]*) echo "HEIGHT must be a number of pixels, not '$height'" >&2; exit 2 ;; esac
browser=$(command -v chromium || command -v chromium-browser || command -v google-chrome || true)
[ -n "$browser" ] || { echo "no chromium found (apt-get install chromium)" >&2; exit 2; }
"$browser" --headless --no-sandbox --disable-gpu --hide-scrollbars \
  --window-size=1200,"$height" --screenshot="$out" "file://$page" 2>/dev/null
[ -s "$out" ] || { echo "chromium wrote no image" >&2; exit 1; }
echo "rendered $page to $out"
