"""JPEG: ours (libturbojpeg) vs Pillow (its own bundled libjpeg-turbo).

Decoding one file: both use the accurate integer IDCT and smooth ("fancy") chroma upsampling, so
the pixels agree within 1 level (different libjpeg-turbo versions and SIMD paths may round
differently); in practice they are identical. Encoding: our file decoded by Pillow must match
our own decode of it within 1 level, and the source within the error JPEG itself makes (checked
as PSNR against Pillow's encode of the same image at the same settings, minus 0.5 dB).
"""
import json
import subprocess

import numpy as np
import pytest

from conftest import BUILD_DIR

Image = pytest.importorskip("PIL.Image")

SUBSAMPLING = {"444": 0, "422": 1, "420": 2}  # Pillow's codes


@pytest.fixture(scope="module")
def media_tool():
    path = BUILD_DIR / "tests" / "io" / "media_tool"
    if not path.exists():
        pytest.skip(f"media_tool not built at {path}")
    return path


def make_image(height=96, width=128, seed=0):
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:height, 0:width]
    img = np.stack([x * 255 / width, y * 255 / height, 128 + 60 * np.sin((x + y) / 9)], axis=-1)
    img[20:40, 30:70] = [250, 20, 30]  # a saturated block: hard for 4:2:0
    img += rng.normal(0, 4, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def psnr(a, b):
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return 10 * np.log10(255.0 ** 2 / mse)


def pillow_decode(path):
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))


@pytest.mark.parametrize("subsampling", sorted(SUBSAMPLING))
@pytest.mark.parametrize("quality", [50, 90])
def test_pillow_files_decode_like_pillow(tmp_path, media_tool, subsampling, quality):
    src = tmp_path / "pillow.jpg"
    Image.fromarray(make_image()).save(src, quality=quality, subsampling=SUBSAMPLING[subsampling])
    out = tmp_path / "ours.npy"
    subprocess.run([str(media_tool), "decode-jpeg", str(src), str(out)], check=True)
    ours = np.load(out)
    ref = pillow_decode(src)
    assert ours.shape == ref.shape == (96, 128, 3) and ours.dtype == np.uint8
    assert np.abs(ours.astype(int) - ref.astype(int)).max() <= 1


@pytest.mark.parametrize("subsampling", sorted(SUBSAMPLING))
@pytest.mark.parametrize("quality", [50, 90])
def test_our_files_decode_in_pillow(tmp_path, media_tool, run_fluxvla, subsampling, quality):
    img = make_image()
    np.save(tmp_path / "src.npy", img)
    ours_jpg = tmp_path / "ours.jpg"
    subprocess.run([str(media_tool), "encode-jpeg", str(tmp_path / "src.npy"), str(ours_jpg), str(quality),
                    subsampling], check=True)
    info = json.loads(run_fluxvla("io", "inspect", ours_jpg, "--json").stdout)
    assert (info["width"], info["height"], info["subsampling"]) == (128, 96, subsampling)
    with Image.open(ours_jpg) as im:
        assert im.size == (128, 96) and im.format == "JPEG"
    by_pillow = pillow_decode(ours_jpg)
    subprocess.run([str(media_tool), "decode-jpeg", str(ours_jpg), str(tmp_path / "back.npy")], check=True)
    by_us = np.load(tmp_path / "back.npy")
    assert np.abs(by_pillow.astype(int) - by_us.astype(int)).max() <= 1
    ref_jpg = tmp_path / "pillow.jpg"
    Image.fromarray(img).save(ref_jpg, quality=quality, subsampling=SUBSAMPLING[subsampling])
    assert psnr(by_pillow, img) >= psnr(pillow_decode(ref_jpg), img) - 0.5


def test_corrupt_files_are_errors_not_crashes(tmp_path, media_tool):
    src = tmp_path / "good.jpg"
    Image.fromarray(make_image()).save(src, quality=80)
    good = src.read_bytes()
    sos = good.index(b"\xff\xda")
    cases = {
        "empty": b"",
        "header_only": good[:sos],
        "half_scan": good[: sos + (len(good) - sos) // 2],
        "garbage": b"\xff\xd8\xff" + bytes(range(256)) * 4,
        "no_image": good[:4] + b"\xc9\x10" + good[6:],  # APP0 length past the end: libjpeg finds no image
    }
    for name, data in cases.items():
        path = tmp_path / f"{name}.jpg"
        path.write_bytes(data)
        proc = subprocess.run([str(media_tool), "decode-jpeg", str(path), str(tmp_path / "x.npy")],
                              capture_output=True, text=True)
        assert proc.returncode == 1, (name, proc.stderr)
        assert f"{name}.jpg" in proc.stderr
    proc = subprocess.run([str(media_tool), "decode-jpeg", str(tmp_path / "no_image.jpg"), str(tmp_path / "x.npy"),
                           "lenient"], capture_output=True, text=True)
    assert proc.returncode == 1 and "no_image.jpg" in proc.stderr and "contains no image" in proc.stderr, proc.stderr
    # Lenient mode returns the partial image (Pillow's LOAD_TRUNCATED_IMAGES does the same).
    proc = subprocess.run([str(media_tool), "decode-jpeg", str(tmp_path / "half_scan.jpg"), str(tmp_path / "p.npy"),
                           "lenient"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert np.load(tmp_path / "p.npy").shape == (96, 128, 3)


def test_lenient_decode_refuses_an_error_that_follows_a_warning(tmp_path, media_tool):
    """A progressive file (Pillow's, 10 scans) whose first scan is damaged makes libjpeg warn ("bad
    Huffman code"): the lenient decode returns it, like Pillow's. Damaging the fourth scan's header
    too adds a fatal error after that warning: the lenient decode must then fail by name, as Pillow
    does by default. (libturbojpeg 2.1 reports such an error as a warning, and a progressive file is
    read whole before any row is written: trusting it returned an image never decoded, all zeros,
    which is also what Pillow's LOAD_TRUNCATED_IMAGES gives.)"""
    src = tmp_path / "good.jpg"
    Image.fromarray(make_image()).save(src, quality=80, progressive=True)
    good = src.read_bytes()
    scans = [i for i in range(len(good) - 1) if good[i] == 0xFF and good[i + 1] == 0xDA]
    assert len(scans) >= 4
    data0 = scans[0] + 2 + int.from_bytes(good[scans[0] + 2:scans[0] + 4], "big")
    warned = bytearray(good)
    warned[data0 + 5:data0 + 11] = b"\xfe" * 6
    bad = bytearray(warned)
    bad[scans[3] + 5] = 0x77  # a component id the frame does not have: "Invalid component ID 119 in SOS"
    (tmp_path / "warned.jpg").write_bytes(warned)
    (tmp_path / "bad.jpg").write_bytes(bad)

    def decode(name, *mode):
        return subprocess.run([str(media_tool), "decode-jpeg", str(tmp_path / name), str(tmp_path / "o.npy"), *mode],
                              capture_output=True, text=True)

    proc = decode("warned.jpg", "lenient")
    assert proc.returncode == 0, proc.stderr
    ours = np.load(tmp_path / "o.npy")
    assert np.abs(ours.astype(int) - pillow_decode(tmp_path / "warned.jpg").astype(int)).max() <= 1
    proc = decode("warned.jpg")
    assert proc.returncode == 1 and "warned.jpg" in proc.stderr and "bad Huffman code" in proc.stderr, proc.stderr
    for mode in ((), ("lenient",)):
        proc = decode("bad.jpg", *mode)
        assert proc.returncode == 1 and "bad.jpg" in proc.stderr, (mode, proc.stderr)
    assert "Invalid component ID 119 in SOS" in proc.stderr, proc.stderr
    with pytest.raises(OSError):
        pillow_decode(tmp_path / "bad.jpg")
