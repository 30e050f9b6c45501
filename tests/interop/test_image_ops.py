"""The image kernels of the sample pipeline (src/fluxvla/data/pipeline/image_ops.h) against
independent references, through tests/data/tools/image_op_tool.

- resize bilinear / nearest vs Pillow's Image.resize (BILINEAR / NEAREST): bit-identical, up- and
  downscaling, integer and non-integer factors, one axis only; area vs Pillow's BOX: within 1
  level (Pillow rounds its horizontal pass to uint8, ours rounds once), and the exact block mean
  for integer factors.
- letterbox vs Pillow's two passes + paste; crop vs numpy slicing: identical.
- rotate vs Pillow's Image.rotate(BILINEAR, fillcolor): same center and direction; within 1 level
  where both bilinear neighbours are inside the image (Pillow truncates, we round); in the border
  band the edge conventions differ (measured, reported). Also vs a numpy version of our formula.
- brightness / contrast / saturation / hue and to_chw_float vs numpy versions of the formulas the
  header states (torchvision's float formulas; hue via torchvision's rgb->hsv->rgb).

Every case reports the max abs difference and the fraction of exactly equal values (printed in
the terminal summary); the asserts are the header's bounds.
"""
import math
import subprocess

import numpy as np
import pytest

from conftest import BUILD_DIR

Image = pytest.importorskip("PIL.Image")

SEED = 20240612
RESULTS = []


@pytest.fixture(scope="module")
def tool():
    path = BUILD_DIR / "tests" / "data" / "image_op_tool"
    if not path.exists():
        pytest.skip(f"image_op_tool not built at {path}")
    return path


@pytest.fixture(scope="module", autouse=True)
def report(request):
    yield
    reporter = request.config.pluginmanager.get_plugin("terminalreporter")
    capture = request.config.pluginmanager.get_plugin("capturemanager")
    if reporter is None or capture is None or not RESULTS:
        return
    with capture.global_and_fixture_disabled():  # shown with -q too, after the module's tests
        reporter.write_line("")
        reporter.write_line(f"{'case':66s} {'max|diff|':>10s} {'equal':>8s}")
        for name, max_diff, equal in RESULTS:
            reporter.write_line(f"{name:66s} {max_diff:10.3g} {equal:8.2%}")


@pytest.fixture
def run_op(tool, tmp_path):
    def run(img, *args):
        src, dst = tmp_path / "in.npy", tmp_path / "out.npy"
        np.save(src, np.ascontiguousarray(img))
        proc = subprocess.run([str(tool), str(src), str(dst), *map(str, args)], capture_output=True, text=True)
        if proc.returncode != 0:
            raise AssertionError(f"image_op_tool {' '.join(map(str, args))} failed:\n{proc.stderr}")
        return np.load(dst)
    return run


def compare(name, ours, ref):
    assert ours.shape == ref.shape, (name, ours.shape, ref.shape)
    diff = np.abs(ours.astype(np.float64) - ref.astype(np.float64))
    max_diff = float(diff.max()) if diff.size else 0.0
    equal = float((diff == 0).mean()) if diff.size else 1.0
    RESULTS.append((name, max_diff, equal))
    return max_diff, equal


def make_image(h, w, kind, seed=SEED):
    """'noise': uniform random (worst case for rounding); 'smooth': gradients + blobs, like a camera."""
    rng = np.random.default_rng(seed + h * 1000 + w)
    if kind == "noise":
        return rng.integers(0, 256, size=(h, w, 3), dtype=np.uint8)
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    img = np.stack([255 * x / max(w - 1, 1), 255 * y / max(h - 1, 1),
                    127.5 + 127.5 * np.sin(x / 5.0 + y / 7.0)], axis=-1)
    img += rng.normal(0, 6, size=img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


PIL_FILTER = {"bilinear": Image.Resampling.BILINEAR, "area": Image.Resampling.BOX, "nearest": Image.Resampling.NEAREST}

# (in_h, in_w, out_h, out_w): down and up, integer and non-integer factors, one axis only.
RESIZE_CASES = [
    (256, 256, 224, 224),  # 8/7: the pi0 camera path
    (224, 224, 192, 192),
    (480, 640, 224, 224),  # non-uniform, non-integer
    (100, 150, 37, 61),
    (64, 64, 32, 32),      # integer factor 2
    (96, 96, 32, 32),      # integer factor 3
    (37, 61, 100, 150),    # upscale, non-integer
    (64, 64, 224, 224),    # upscale 3.5
    (16, 16, 48, 48),      # upscale integer
    (224, 224, 224, 112),  # width only
    (224, 224, 112, 224),  # height only
    (50, 70, 70, 50),      # up on one axis, down on the other
    (7, 5, 3, 2),          # tiny
    (3, 2, 2, 3),          # ties of nearest (in/out = 2/3: centers on integers)
]


def pillow_two_pass(img, oh, ow, resample):
    """Pillow's horizontal pass, then its vertical pass (each a one-axis Image.resize, which runs
    exactly that pass): the pass order of Pillow <= 12 and of Pillow 13 for most sizes."""
    im = Image.fromarray(img)
    if ow != img.shape[1]:
        im = im.resize((ow, img.shape[0]), resample)
    if oh != img.shape[0]:
        im = im.resize((ow, oh), resample)
    return np.asarray(im)


@pytest.mark.parametrize("kind", ["noise", "smooth"])
@pytest.mark.parametrize("filt", ["bilinear", "nearest", "area"])
@pytest.mark.parametrize("case", RESIZE_CASES, ids=lambda c: f"{c[0]}x{c[1]}-{c[2]}x{c[3]}")
def test_resize_vs_pillow(run_op, case, filt, kind):
    ih, iw, oh, ow = case
    img = make_image(ih, iw, kind)
    ours = run_op(img, "resize", oh, ow, filt)
    label = f"{filt:8s} {kind:6s} {ih}x{iw}->{oh}x{ow}"
    direct = np.asarray(Image.fromarray(img).resize((ow, oh), PIL_FILTER[filt]))
    max_direct, _ = compare(f"resize {label} vs Image.resize", ours, direct)
    if filt == "nearest":
        assert max_direct == 0, "nearest: header promises bit-identical to Pillow"
        return
    # Pillow 13 runs the vertical pass first when the height shrinks much more than the width
    # (python-pillow/Pillow#9549); the other order rounds its intermediate differently.
    assert max_direct <= 1, f"{filt}: header promises within 1 level of Pillow's Image.resize"
    if (oh != ih) and (ow != iw):
        max_two, _ = compare(f"resize {label} vs Pillow H-then-V", ours, pillow_two_pass(img, oh, ow, PIL_FILTER[filt]))
    else:
        max_two = max_direct
    if filt == "bilinear":
        assert max_two == 0, "bilinear: header promises bit-identical to Pillow's horizontal-then-vertical passes"
    else:
        assert max_two <= 1, "area: header promises within 1 level of Pillow's BOX"


@pytest.mark.parametrize("factor", [2, 4, 7])
def test_area_integer_factor_is_the_block_mean(run_op, factor):
    img = make_image(14 * factor, 8 * factor, "noise")
    ours = run_op(img, "resize", 14, 8, "area")
    mean = img.reshape(14, factor, 8, factor, 3).astype(np.float64).mean(axis=(1, 3))
    max_diff, _ = compare(f"resize area noise block mean x{factor}", ours, np.floor(mean + 0.5))
    assert max_diff == 0


def test_resize_stack_is_per_frame(run_op):
    frames = np.stack([make_image(60, 80, "noise", seed=SEED + t) for t in range(3)])
    ours = run_op(frames, "resize", 45, 33, "bilinear")
    ref = np.stack([np.asarray(Image.fromarray(f).resize((33, 45), Image.Resampling.BILINEAR)) for f in frames])
    assert compare("resize bilinear stack [3,60,80,3]->[3,45,33,3]", ours, ref)[0] == 0


@pytest.mark.parametrize("case", [(120, 200, 224, 224), (300, 100, 224, 224), (90, 160, 64, 80)])
def test_letterbox_vs_pillow_paste(run_op, case):
    ih, iw, oh, ow = case
    img = make_image(ih, iw, "smooth")
    ours = run_op(img, "letterbox", oh, ow, "bilinear", 17)
    s = min(oh / ih, ow / iw)
    rh, rw = min(max(round(ih * s), 1), oh), min(max(round(iw * s), 1), ow)
    canvas = Image.new("RGB", (ow, oh), (17, 17, 17))
    scaled = Image.fromarray(pillow_two_pass(img, rh, rw, Image.Resampling.BILINEAR))
    canvas.paste(scaled, ((ow - rw) // 2, (oh - rh) // 2))
    assert compare(f"letterbox bilinear {ih}x{iw}->{oh}x{ow}", ours, np.asarray(canvas))[0] == 0


def test_crop_is_slicing(run_op):
    img = make_image(50, 70, "noise")
    ours = run_op(img, "crop", 3, 11, 40, 52)
    assert compare("crop 50x70 [3:43, 11:63]", ours, img[3:43, 11:63])[0] == 0


# --- rotate -------------------------------------------------------------------------------------

def source_coords(h, w, degrees):
    """Source position (pixel-center coordinates) of each output pixel, rotating about the center."""
    a = math.radians(degrees)
    c, s = math.cos(a), math.sin(a)
    cy, cx = (h - 1) / 2, (w - 1) / 2
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    dx, dy = x - cx, y - cy
    return c * dx - s * dy + cx, s * dx + c * dy + cy


def rotate_numpy(img, degrees, fill):
    """The formula image_ops.h documents: inverse map, bilinear, neighbours outside read as fill."""
    h, w = img.shape[:2]
    sx, sy = source_coords(h, w, degrees)
    x0, y0 = np.floor(sx), np.floor(sy)
    fx, fy = (sx - x0)[..., None], (sy - y0)[..., None]
    x0, y0 = x0.astype(np.int64), y0.astype(np.int64)
    padded = np.full((h + 4, w + 4, 3), fill, np.float64)
    padded[2:-2, 2:-2] = img

    def at(yy, xx):
        return padded[np.clip(yy, -2, h + 1) + 2, np.clip(xx, -2, w + 1) + 2]

    v = (1 - fy) * ((1 - fx) * at(y0, x0) + fx * at(y0, x0 + 1)) + fy * ((1 - fx) * at(y0 + 1, x0) + fx * at(y0 + 1, x0 + 1))
    out = np.clip(np.floor(v + 0.5), 0, 255)
    outside = (sx < -0.5) | (sy < -0.5) | (sx > w - 0.5) | (sy > h - 0.5)
    out[outside] = fill
    return out


ROTATE_CASES = [(64, 64, 5.0), (64, 64, -12.5), (64, 64, 30.0), (64, 64, 90.0), (48, 80, 33.3), (48, 80, -7.0),
                (224, 224, 3.7), (31, 45, 180.0), (40, 40, 1e-3)]


@pytest.mark.parametrize("case", ROTATE_CASES, ids=lambda c: f"{c[0]}x{c[1]}@{c[2]}")
def test_rotate_vs_pillow(run_op, case):
    h, w, degrees = case
    img = make_image(h, w, "smooth")
    fill = 40
    ours = run_op(img, "rotate", degrees, fill).astype(np.int64)
    ref = np.asarray(Image.fromarray(img).rotate(degrees, resample=Image.Resampling.BILINEAR,
                                                 fillcolor=(fill, fill, fill))).astype(np.int64)
    sx, sy = source_coords(h, w, degrees)
    # Both bilinear neighbours inside the image: no fill blending (ours) and no edge clamping (Pillow).
    inner = (sx >= 0) & (sy >= 0) & (sx <= w - 1) & (sy <= h - 1)
    name = f"{h}x{w} {degrees:g} deg"
    max_inner, _ = compare(f"rotate vs Pillow, interior   {name}", ours[inner], ref[inner])
    compare(f"rotate vs Pillow, whole image {name}", ours, ref)
    # Ours rounds, Pillow truncates, so ours - Pillow is 0 or +1 in the interior.
    assert max_inner <= 1, "rotate: header promises within 1 level of Pillow inside the image"
    max_np, _ = compare(f"rotate vs numpy formula       {name}", ours, rotate_numpy(img, degrees, fill))
    assert max_np <= 1


# --- photometric and CHW ----------------------------------------------------------------------

def gray(x):
    return 0.299 * x[..., 0] + 0.587 * x[..., 1] + 0.114 * x[..., 2]


def to_u8(v):
    return np.clip(np.floor(v + 0.5), 0, 255)


def rgb_to_hsv(rgb):  # torchvision's _rgb2hsv, in numpy (float in [0, 1])
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    maxc, minc = rgb.max(-1), rgb.min(-1)
    eqc = maxc == minc
    cr = maxc - minc
    s = cr / np.where(eqc, 1.0, maxc)
    cr_div = np.where(eqc, 1.0, cr)
    rc, gc, bc = (maxc - r) / cr_div, (maxc - g) / cr_div, (maxc - b) / cr_div
    hr = (maxc == r) * (bc - gc)
    hg = ((maxc == g) & (maxc != r)) * (2.0 + rc - bc)
    hb = ((maxc != g) & (maxc != r)) * (4.0 + gc - rc)
    h = np.fmod((hr + hg + hb) / 6.0 + 1.0, 1.0)
    return h, s, maxc


def hsv_to_rgb(h, s, v):  # torchvision's _hsv2rgb, in numpy
    i = np.floor(h * 6.0)
    f = h * 6.0 - i
    i = i.astype(np.int64) % 6
    p, q, t = v * (1 - s), v * (1 - s * f), v * (1 - s * (1 - f))
    table = np.stack([np.stack([v, q, p, p, t, v], -1), np.stack([t, v, v, q, p, p], -1),
                      np.stack([p, p, t, v, v, q], -1)], -1)  # [..., 6, 3]
    return np.take_along_axis(table, i[..., None, None], axis=-2)[..., 0, :]


def adjust_hue_numpy(img, shift):
    h, s, v = rgb_to_hsv(img.astype(np.float64) / 255.0)
    return to_u8(hsv_to_rgb(np.mod(h + shift, 1.0), s, v) * 255.0)


PHOTOMETRIC = [
    ("brightness", 0.6, lambda x, f: to_u8(x * f)),
    ("brightness", 1.37, lambda x, f: to_u8(x * f)),
    ("contrast", 0.5, lambda x, f: to_u8((x - gray(x).mean()) * f + gray(x).mean())),
    ("contrast", 1.8, lambda x, f: to_u8((x - gray(x).mean()) * f + gray(x).mean())),
    ("saturation", 0.0, lambda x, f: to_u8((x - gray(x)[..., None]) * f + gray(x)[..., None])),
    ("saturation", 1.6, lambda x, f: to_u8((x - gray(x)[..., None]) * f + gray(x)[..., None])),
    ("hue", 0.1, lambda x, f: adjust_hue_numpy(x, f)),
    ("hue", -0.37, lambda x, f: adjust_hue_numpy(x, f)),
    ("hue", 0.5, lambda x, f: adjust_hue_numpy(x, f)),
]


@pytest.mark.parametrize("op,factor,ref_fn", PHOTOMETRIC, ids=lambda v: str(v) if not callable(v) else "")
def test_photometric_vs_numpy(run_op, op, factor, ref_fn):
    img = make_image(64, 96, "noise")
    img[:4] = img[:4, :, :1]  # some gray pixels (hue undefined, saturation 0)
    ours = run_op(img, op, factor)
    ref = ref_fn(img.astype(np.float64), factor)
    max_diff, equal = compare(f"{op} {factor:g}", ours, ref)
    # Same formulas in double on both sides; evaluation order differs (hue: sector arithmetic), so
    # values within ~1e-12 of a .5 tie may round apart.
    assert max_diff <= 1 and equal > 0.99


@pytest.mark.parametrize("mean,std", [((0.5, 0.5, 0.5), (0.5, 0.5, 0.5)), ((0.485, 0.456, 0.406), (0.229, 0.224, 0.225)),
                                      ((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))])
def test_to_chw_float_vs_numpy(run_op, mean, std):
    img = np.stack([make_image(20, 30, "noise", seed=SEED + t) for t in range(2)])
    ours = run_op(img, "to_chw_float", *mean, *std)
    assert ours.dtype == np.float32
    ref = (img.astype(np.float64) / 255.0 - np.array(mean)) / np.array(std)
    ref = ref.transpose(0, 3, 1, 2)
    max_diff, _ = compare(f"to_chw_float mean={mean} std={std}", ours, ref)
    assert max_diff <= 2e-6 * max(1.0, float(np.abs(ref).max()))
