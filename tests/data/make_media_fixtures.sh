#!/usr/bin/env bash
# Regenerates the small video fixtures under tests/data/media/ used by
# common/media/video_ingest_test.cc. The fixtures are committed; this script documents how
# each one was made (Debian 12 ffmpeg 5.1 with libx264). Re-running it may change bytes
# (encoder versions) but not the properties the tests assert.
#
# Source: tests/data/grid/bbaf2n.mpg, GRID corpus (Cooke, Barker, Cunningham & Shao, 2006),
# CC BY 4.0: 360x288, 25 fps, 3.0 s (75 frames), MPEG-1 video + MP2 audio.
set -euo pipefail
cd "$(dirname "$0")"
SRC=grid/bbaf2n.mpg
OUT=media
mkdir -p "$OUT"
FF=(ffmpeg -hide_banner -loglevel error -y -nostdin)
# Deterministic x264 output: one thread, fixed settings, no audio, no encoder tag noise.
X264=(-c:v libx264 -preset slow -crf 28 -pix_fmt yuv420p -threads 1 -an -fflags +bitexact)

# 1. grid_h264.mp4: the whole 3.0 s clip re-encoded to H.264 in MP4 (moov in front so the
#    truncated copy below still has its index). 360x288, 25 fps, 75 frames.
"${FF[@]}" -i "$SRC" "${X264[@]}" -movflags +faststart "$OUT/grid_h264.mp4"

# 2. portrait_rot90.mp4 / portrait_rot270.mp4: phone-style portrait clips. The coded frames
#    stay landscape 360x288; the stream carries a display matrix, so a correct reader shows
#    288x360 frames. ffmpeg 5.1 has no -display_rotation (that arrived in 6.0); the legacy
#    "rotate" tag, applied while stream-copying, writes the display matrix, but with 5.1's
#    sign: rotate=270 gives ffprobe "rotation=-90", i.e. turn 90 degrees CLOCKWISE to show,
#    which is what an iPhone held upright writes. rotate=90 gives ffprobe "rotation=90"
#    (turn 90 degrees counter-clockwise). First 1.0 s (25 frames) of the clip.
#    portrait_rot{90,270}_ref0.jpg: frame 0 as ffmpeg itself shows it (its autorotation is
#    the ground truth the test compares our decoded frame against).
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
"${FF[@]}" -i "$SRC" -t 1.0 "${X264[@]}" "$TMP/landscape.mp4"
"${FF[@]}" -i "$TMP/landscape.mp4" -c copy -metadata:s:v:0 rotate=270 -fflags +bitexact "$OUT/portrait_rot90.mp4"
"${FF[@]}" -i "$TMP/landscape.mp4" -c copy -metadata:s:v:0 rotate=90 -fflags +bitexact "$OUT/portrait_rot270.mp4"
for r in 90 270; do
  "${FF[@]}" -i "$OUT/portrait_rot$r.mp4" -frames:v 1 -q:v 2 "$OUT/portrait_rot${r}_ref0.jpg"
done

# 3. truncated.mp4: the first 40 % of the bytes of grid_h264.mp4. The moov index (in front)
#    still promises 75 frames / 3.0 s, but the media data stops early.
SIZE=$(stat -c %s "$OUT/grid_h264.mp4")
head -c $((SIZE * 40 / 100)) "$OUT/grid_h264.mp4" > "$OUT/truncated.mp4"

# 3b. truncated_nomoov.mp4: the first 40 % of a default (moov-at-end) MP4 of the same clip,
#     what an interrupted upload of a phone recording looks like: no index at all.
"${FF[@]}" -i "$SRC" "${X264[@]}" "$TMP/moov_at_end.mp4"
SIZE=$(stat -c %s "$TMP/moov_at_end.mp4")
head -c $((SIZE * 40 / 100)) "$TMP/moov_at_end.mp4" > "$OUT/truncated_nomoov.mp4"

# 4. random.bin: 16 KiB of seeded pseudo-random bytes (not a container).
python3 -c 'import random,sys; random.seed(1234); sys.stdout.buffer.write(bytes(random.getrandbits(8) for _ in range(16384)))' > "$OUT/random.bin"

# 5. empty.mp4: zero bytes.
: > "$OUT/empty.mp4"

# 6. tiny_32x24.mp4: 1.0 s scaled to 32x24 (below the 64 px minimum short side).
"${FF[@]}" -i "$SRC" -t 1.0 -vf scale=32:24 "${X264[@]}" "$OUT/tiny_32x24.mp4"

# 7. short_0p2s.mp4: the first 0.2 s (5 frames), below the 0.5 s minimum duration.
"${FF[@]}" -i "$SRC" -t 0.2 "${X264[@]}" "$OUT/short_0p2s.mp4"

# 8. audio_only.m4a: the clip's audio track alone (AAC, 32 kb/s), no video stream.
"${FF[@]}" -i "$SRC" -vn -c:a aac -b:a 32k -fflags +bitexact "$OUT/audio_only.m4a"

ls -l "$OUT"
