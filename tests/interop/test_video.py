"""Video: ours (FFmpeg 5.1 from Debian) vs PyAV (its own bundled FFmpeg) on the same files.

Tolerances and why:
- Same file, ours vs PyAV: both decode the same bitstream (dav1d / FFmpeg's h264 are
  bit-exact) and convert YUV -> RGB with swscale's bilinear BT.601 path, so pixels agree within
  1 level (measured: identical); 1 leaves room for swscale SIMD rounding across versions.
- Decoded vs the RGB source: lossy by design. yuv420p alone keeps one chroma sample per 2x2
  block, so saturated colour edges lose up to ~100 levels whatever the codec; the bound is
  therefore relative: the mean error may exceed a pure yuv420p round trip of the same frames
  (no codec) by at most 3 levels (crf 30), and PSNR must stay >= 30 dB.
"""
import json
import subprocess

import numpy as np
import pytest

from conftest import BUILD_DIR

av = pytest.importorskip("av")

FPS = 30


@pytest.fixture(scope="module")
def media_tool():
    path = BUILD_DIR / "tests" / "io" / "media_tool"
    if not path.exists():
        pytest.skip(f"media_tool not built at {path}")
    return path


def make_frames(n, height=96, width=128, seed=0, first=0):
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:height, 0:width]
    out = []
    for k in range(first, first + n):
        img = np.stack([x * 255 / width, y * 255 / height, 128 + 60 * np.sin((x + y + 5 * k) / 9)], axis=-1)
        img[10:30, 20:50] = [250, 20, 30]
        img[0:16, 0:16] = 10 + 20 * (k % 12)  # frame marker
        out.append(np.clip(img + rng.normal(0, 3, img.shape), 0, 255).astype(np.uint8))
    return np.stack(out)


def marker(frame):
    return int(round((frame[4:12, 4:12, 1].mean() - 10) / 20))


def pyav_encode(path, frames, codec, fps=FPS):
    """LeRobot's encoder settings (g=2, crf=30, yuv420p) through PyAV."""
    with av.open(str(path), "w") as out:
        stream = out.add_stream(codec, rate=fps, options={"g": "2", "crf": "30"})
        stream.pix_fmt = "yuv420p"
        stream.height, stream.width = frames.shape[1:3]
        for img in frames:
            for packet in stream.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                out.mux(packet)
        for packet in stream.encode():
            out.mux(packet)


def pyav_decode_all(path):
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        info = {"codec": stream.codec_context.name, "pix_fmt": stream.codec_context.pix_fmt,
                "fps": float(stream.average_rate)}
        frames, times = [], []
        for frame in container.decode(stream):
            frames.append(frame.to_ndarray(format="rgb24"))
            times.append(float(frame.pts * stream.time_base))
        return np.stack(frames), times, info


def ours_decode(media_tool, path, timestamps, out, tolerance=None):
    cmd = [str(media_tool), "decode-video", str(path), str(out), ",".join(repr(float(t)) for t in timestamps)]
    if tolerance is not None:
        cmd.append(str(tolerance))
    subprocess.run(cmd, check=True)
    return np.load(out)


def yuv420p_round_trip(frames):
    out = []
    for img in frames:
        f = av.VideoFrame.from_ndarray(img, format="rgb24").reformat(format="yuv420p")
        out.append(f.reformat(format="rgb24").to_ndarray())
    return np.stack(out)


def mean_abs(a, b):
    return float(np.abs(a.astype(np.int64) - b.astype(np.int64)).mean())


def psnr(a, b):
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return 10 * np.log10(255.0 ** 2 / mse)


@pytest.mark.parametrize("codec", ["libsvtav1", "libx264"])
def test_pyav_encoded_files_decode_like_pyav(tmp_path, media_tool, codec):
    if codec not in av.codecs_available:
        pytest.skip(f"PyAV lacks {codec}")
    frames = make_frames(24)
    path = tmp_path / f"{codec}.mp4"
    pyav_encode(path, frames, codec)
    ref, times, _ = pyav_decode_all(path)
    assert np.allclose(times, np.arange(24) / FPS, atol=1e-9)
    rng = np.random.default_rng(1)
    # LeRobot-like queries: random frames, and [t - 1/fps, t] windows, in one call.
    idx = list(rng.integers(0, 24, 6)) + [10, 11, 23, 0]
    ours = ours_decode(media_tool, path, [i / FPS for i in idx], tmp_path / "o.npy")
    for row, i in enumerate(idx):
        assert np.abs(ours[row].astype(int) - ref[i].astype(int)).max() <= 1, (row, i)


@pytest.mark.parametrize("codec,encoder", [("av1", "libsvtav1"), ("h264", "libx264")])
def test_our_files_decode_in_pyav(tmp_path, media_tool, run_fluxvla, codec, encoder):
    frames = make_frames(20)
    np.save(tmp_path / "src.npy", frames)
    path = tmp_path / "ours.mp4"
    proc = subprocess.run([str(media_tool), "encode-video", str(tmp_path / "src.npy"), str(path), codec, str(FPS)],
                          check=True, capture_output=True, text=True)
    assert proc.stdout.strip() == encoder
    ref, times, stream = pyav_decode_all(path)
    assert len(ref) == 20
    assert stream["codec"] in ({"av1", "libdav1d"} if codec == "av1" else {"h264"})
    assert stream["pix_fmt"] == "yuv420p"
    assert stream["fps"] == FPS
    np.testing.assert_allclose(times, np.arange(20) / FPS, atol=1e-9)
    ours = ours_decode(media_tool, path, np.arange(20) / FPS, tmp_path / "o.npy")
    assert np.abs(ours.astype(int) - ref.astype(int)).max() <= 1
    assert [marker(f) for f in ours] == [k % 12 for k in range(20)]
    assert mean_abs(ours, frames) <= mean_abs(yuv420p_round_trip(frames), frames) + 3.0
    assert psnr(ours, frames) >= 30.0
    # inspect's frame list matches PyAV's packet timestamps.
    info = json.loads(run_fluxvla("io", "inspect", path, "--json").stdout)
    s = info["streams"][0]
    assert (s["codec"], s["width"], s["height"], s["pix_fmt"], s["fps"]) == (codec, 128, 96, "yuv420p", FPS)
    assert s["num_frames"] == 20
    with av.open(str(path)) as container:
        st = container.streams.video[0]
        pts = sorted(float(p.pts * st.time_base) for p in container.demux(st) if p.pts is not None)
    np.testing.assert_allclose(s["timestamps_s"], pts, atol=1e-12)


def test_tolerance_errors_name_request_and_nearest(tmp_path, media_tool):
    np.save(tmp_path / "src.npy", make_frames(6, 64, 64))
    path = tmp_path / "v.mp4"
    subprocess.run([str(media_tool), "encode-video", str(tmp_path / "src.npy"), str(path), "av1", str(FPS)],
                   check=True, capture_output=True)
    proc = subprocess.run([str(media_tool), "decode-video", str(path), str(tmp_path / "o.npy"), str(2.5 / FPS)],
                          capture_output=True, text=True)
    assert proc.returncode == 1
    assert "v.mp4" in proc.stderr and "0.083333" in proc.stderr and "nearest frame is at 0.066667" in proc.stderr
    # A looser tolerance accepts the same request.
    ours = ours_decode(media_tool, path, [2.5 / FPS], tmp_path / "o.npy", tolerance=0.02)
    assert marker(ours[0]) in (2, 3)


@pytest.mark.parametrize("codec", ["av1", "h264"])
def test_concatenated_episodes_match_pyav_at_lerobot_v3_offsets(tmp_path, media_tool, codec):
    lengths = [9, 5, 12]
    inputs, first = [], 0
    for e, n in enumerate(lengths):
        np.save(tmp_path / f"ep{e}.npy", make_frames(n, 64, 64, seed=e, first=first))
        inputs.append(tmp_path / f"episode_{e:06d}.mp4")
        subprocess.run([str(media_tool), "encode-video", str(tmp_path / f"ep{e}.npy"), str(inputs[-1]), codec,
                        str(FPS)], check=True, capture_output=True)
        first += n
    out = tmp_path / "file-000.mp4"
    proc = subprocess.run([str(media_tool), "concat-video", str(out), *map(str, inputs)], check=True,
                          capture_output=True, text=True)
    segments = json.loads(proc.stdout)
    offset = 0
    for seg, n in zip(segments, lengths):
        assert seg["num_frames"] == n and seg["offset_frames"] == offset
        assert seg["from_timestamp"] == offset / FPS and seg["to_timestamp"] == (offset + n) / FPS
        offset += n
    ref, times, _ = pyav_decode_all(out)
    assert len(ref) == sum(lengths)
    np.testing.assert_allclose(times, np.arange(sum(lengths)) / FPS, atol=1e-9)
    for e, seg in enumerate(segments):
        own, _, _ = pyav_decode_all(inputs[e])
        for j in range(seg["num_frames"]):
            # LeRobot v3: video time = from_timestamp + timestamp; PyAV finds it within 1e-4 s.
            k = int(np.argmin(np.abs(np.array(times) - (seg["from_timestamp"] + j / FPS))))
            assert abs(times[k] - (seg["from_timestamp"] + j / FPS)) < 1e-4
            assert np.array_equal(ref[k], own[j]), (e, j)  # stream copy: the same pictures
    ours = ours_decode(media_tool, out, [segments[1]["from_timestamp"] + j / FPS for j in range(5)],
                       tmp_path / "o.npy")
    assert [marker(f) for f in ours] == [(9 + j) % 12 for j in range(5)]


def mp4_boxes(data, start=0, end=None):
    """[(type, start, end)] of the ISO BMFF boxes in data[start:end]: a 32-bit big-endian size (1: a
    64-bit size follows the type; 0: to the end) then a 4-character type."""
    end = len(data) if end is None else end
    boxes, pos = [], start
    while pos + 8 <= end:
        size, kind = int.from_bytes(data[pos:pos + 4], "big"), data[pos + 4:pos + 8].decode("latin-1")
        if size == 1:
            size = int.from_bytes(data[pos + 8:pos + 16], "big")
        elif size == 0:
            size = end - pos
        assert size >= 8, (kind, pos, size)
        boxes.append((kind, pos, pos + size))
        pos += size
    return boxes


def test_truncated_files_fail_by_name_unless_they_still_decode_the_frames(tmp_path, media_tool):
    """A prefix of an mp4 must fail with a FluxVLA error (exit 1) naming the file, or decode exactly
    the frames the whole file gives; never a signal, never other frames.

    FFmpeg's mp4 muxer (no faststart) writes ftyp, mdat (the coded frames), then moov (the index:
    sample sizes, offsets and timestamps). A cut at or before moov's start loses the whole index, and
    any cut into mdat also loses frame data: those must fail, the empty file included. A cut inside
    moov is checked at every child box boundary: it may succeed only where FFmpeg still finds
    everything the requested frames need (e.g. only the trailing udta is lost)."""
    np.save(tmp_path / "src.npy", make_frames(10, 64, 64))
    path = tmp_path / "v.mp4"
    subprocess.run([str(media_tool), "encode-video", str(tmp_path / "src.npy"), str(path), "h264", str(FPS)],
                   check=True, capture_output=True)
    good = path.read_bytes()
    boxes = mp4_boxes(good)
    kinds = [k for k, _, _ in boxes]
    assert "mdat" in kinds and kinds[-1] == "moov", kinds  # the layout the rule below relies on
    _, moov_start, moov_end = boxes[-1]
    assert moov_end == len(good)
    times = "0,0.1,0.3"  # frames 0, 3 and 9 of 10: frame 9 is the last in mdat
    reference = ours_decode(media_tool, path, [0, 0.1, 0.3], tmp_path / "ref.npy")
    cuts = set(range(0, len(good), max(1, len(good) // 25)))
    cuts |= {0, moov_start, moov_start + 8, len(good) - 1}
    for _, start, end in mp4_boxes(good, moov_start + 8, moov_end):  # mvhd, trak, udta, ...
        cuts |= {start + 8, end}
    cuts.discard(len(good))
    succeeded = []
    for cut in sorted(cuts):
        bad = tmp_path / "cut.mp4"
        bad.write_bytes(good[:cut])
        out = tmp_path / "o.npy"
        out.unlink(missing_ok=True)
        proc = subprocess.run([str(media_tool), "decode-video", str(bad), str(out), times],
                              capture_output=True, text=True)
        where = f"cut at {cut} of {len(good)} (moov at {moov_start})"
        assert proc.returncode in (0, 1), (where, proc.returncode, proc.stderr)  # 1: a fluxvla::Error
        if cut <= moov_start:
            assert proc.returncode == 1, f"{where}: decoded without its index"
        if proc.returncode == 1:
            message = proc.stderr.strip()
            assert "cut.mp4" in message and len(message) > len(str(bad)) + 10, (where, message)
        else:
            got = np.load(out)
            assert got.shape == reference.shape and np.array_equal(got, reference), f"{where}: other frames"
            succeeded.append(cut)
    # Some cut inside moov fails too (the index itself is required), so the rule above is not vacuous.
    assert len(succeeded) < len([c for c in cuts if c > moov_start]), succeeded
