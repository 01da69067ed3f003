#!/usr/bin/env bash
# The time to download one stored photo through `mars serve`: the median of
# 7 downloads with curl of PHOTO (uploaded first) from a fresh database.
# PHOTO `noise` is a 2600 x 2600 PNG of noise (20 MB: it does not compress).
# usage: scripts/download-bench.sh MARS_BINARY DATABASE_URL PHOTO [PORT]
set -euo pipefail
bin=$1 db=$2 photo=$3 port=${4:-18801}
dir=$(mktemp -d)
MARS_ADMIN_PASSWORD='correct horse battery' "$bin" create-admin --database "$db" carol >/dev/null
"$bin" serve --database "$db" --listen "127.0.0.1:$port" >"$dir/serve.log" 2>&1 &
server=$!
trap 'kill $server 2>/dev/null; rm -rf "$dir"' EXIT
for _ in $(seq 100); do curl -sf "http://127.0.0.1:$port/api/v1/status" >/dev/null && break; sleep 0.2; done
csrf=$(curl -s -c "$dir/jar" -H 'content-type: application/json' \
  -d '{"username":"carol","password":"correct horse battery"}' \
  "http://127.0.0.1:$port/api/v1/auth/login" | python3 -c 'import json,sys; print(json.load(sys.stdin)["csrf_token"])')
if [ "$photo" = noise ]; then
  photo="$dir/noise.png"
  python3 - "$photo" <<'PY'
import random, struct, sys, zlib
w = h = 2600
rows = random.Random(11)
raw = b"".join(b"\x00" + rows.randbytes(w * 3) for _ in range(h))
def chunk(kind, data):
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
       + chunk(b"IDAT", zlib.compress(raw, 1)) + chunk(b"IEND", b""))
open(sys.argv[1], "wb").write(png)
PY
fi
case "$photo" in
  *.png) type=image/png ;;
  *.webp) type=image/webp ;;
  *) type=image/jpeg ;;
esac
hash=$(curl -s -b "$dir/jar" -H "x-csrf-token: $csrf" -H "content-type: $type" --data-binary @"$photo" \
  "http://127.0.0.1:$port/api/v1/photos" | python3 -c 'import json,sys; print(json.load(sys.stdin)["hash"])')
for _ in 1 2 3 4 5 6 7; do
  curl -s -b "$dir/jar" -o /dev/null -w '%{time_total}\n' "http://127.0.0.1:$port/api/v1/photos/$hash"
done | sort -n | sed -n 4p
