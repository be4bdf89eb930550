#!/usr/bin/env bash
# Fetch OpenCV's sample chessboard photos (left01.jpg ... left14.jpg, 9x6 inner
# corners) and OpenCV's own calibration of them (left_intrinsics.yml) from
# Debian's opencv-doc package, into DEST (default data/opencv). Nothing is
# installed: the package is downloaded and unpacked into a temporary folder.
# Needs apt-get (Debian or Ubuntu). Exits 0 without doing anything if the files
# are already there; exits 1 with a message if they cannot be had.
set -euo pipefail
dest=${1:-data/opencv}
if [ -f "$dest/left01.jpg" ] && [ -f "$dest/left_intrinsics.yml" ]; then
  exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
  echo "fetch_opencv_samples: apt-get not found; the sample photos come from Debian's opencv-doc package." >&2
  echo "  Copy left*.jpg and left_intrinsics.yml from OpenCV's samples/data into $dest by hand." >&2
  exit 1
fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cd "$tmp"
echo "fetch_opencv_samples: downloading Debian's opencv-doc package (about 95 MB)..." >&2
if ! apt-get download opencv-doc >/dev/null 2>&1; then
  apt-get update >/dev/null 2>&1 || true
  apt-get download opencv-doc >/dev/null 2>&1 || {
    echo "fetch_opencv_samples: 'apt-get download opencv-doc' failed (no network to Debian's packages?)" >&2
    exit 1
  }
fi
dpkg -x opencv-doc_*.deb pkg
src=pkg/usr/share/doc/opencv-doc/examples/data
cd - >/dev/null
mkdir -p "$dest"
for f in "$tmp/$src"/left[0-9]*.jpg "$tmp/$src"/right[0-9]*.jpg "$tmp/$src"/left_intrinsics.yml; do
  [ -e "$f" ] && cp "$f" "$dest/"
done
# Some releases compress the yml files.
if [ ! -f "$dest/left_intrinsics.yml" ] && [ -f "$tmp/$src/left_intrinsics.yml.gz" ]; then
  gunzip -c "$tmp/$src/left_intrinsics.yml.gz" > "$dest/left_intrinsics.yml"
fi
n=$(ls "$dest"/left[0-9]*.jpg 2>/dev/null | wc -l)
echo "fetch_opencv_samples: $n left images and left_intrinsics.yml in $dest" >&2
[ "$n" -gt 0 ] && [ -f "$dest/left_intrinsics.yml" ]
