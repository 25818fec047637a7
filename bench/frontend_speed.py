"""Cost and accuracy of the feature front end (ORB on both images + stereo matching).

Run: ``python -m bench.frontend_speed [--frames 10] [--recording recordings/easy_dragon]
[--scene easy_dragon] [--cv-threads 1]``. Inputs, each at 752x480 and 1280x720 (presets of
``bench.scenes``), clean and with camera-like noise (a 0.6 px Gaussian blur, then Gaussian noise
of sigma 1.5 grey levels: what a real camera delivers):

* the rendered scene (``--scene``, default ``easy_dragon``: a room of flat-shaded boxes);
* a textured wall: a fronto-parallel plane covered with 1/f ("natural image") texture of
  contrast sigma 20, seen at a disparity of 24 px, moving sideways 3 px per frame;
* the committed 752x480 recording (JPEG-decoded, as ``edge-slam --replay`` sees it), as is.

All inputs are timed interleaved, frame by frame, so that a change of load during the run
disturbs them alike. For each it prints, as a Markdown table, the MEDIAN over frames of:

* FAST candidates per image (strong: at the high threshold; weak: at the low threshold, kept in
  cells without a strong one) and keypoints per image;
* per-thread CPU milliseconds (``time.thread_time``) of the extraction's stages (pyramid, FAST,
  selection over the grid, orientation, descriptors) on the left image, of extracting the right
  image and of stereo matching, each run alone on the calling thread;
* wall milliseconds of ``StereoFrontend.process`` (right image in the worker thread);
* the fraction of left keypoints with a stereo match;

then the noisy / clean ratio of the extraction CPU per input. On rendered frames (which carry the
true inverse depth) and on the wall (true disparity 24 px) it also prints the stereo accuracy:
median ``|disparity - fx * b / z|`` over matched keypoints, and the share off by more than one
pixel of the keypoint's pyramid level ("wrong"). The machine may be shared: CPU time per thread
and medians are used so that other processes disturb the numbers little; compare rows of one run.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from bench.scenes.catalog import PRESETS, SceneParams, build_scene
from bench.scenes.render import to_uint8
from bench.scenes.sequence import SequenceRenderer
from edge.calib.rectify import Rectifier
from edge.features.frontend import StereoFrontend
from edge.features.orb import OrbExtractor
from edge.features.stereo_match import match_stereo
from edge.features.types import LEVEL_SCALE, StereoKeypoints
from edge.native_tuning import keep_freed_memory, limit_blas_threads
from edge.sources.replay import open_replay
from edge.types import GrayImage, RectifiedCamera

Pair = tuple[GrayImage, GrayImage]

#: Camera-like sensor: blur (px), then Gaussian noise (grey levels).
PSF_SIGMA = 0.6
NOISE_SIGMA = 1.5
#: The textured wall: disparity (px), texture contrast (grey-level sigma), sideways motion (px).
WALL_DISPARITY = 24
WALL_CONTRAST = 20.0
WALL_STEP = 3
#: Frames before the wall's motion starts again (the texture is the same for any ``--frames``).
WALL_FRAMES = 100


@dataclass(frozen=True)
class Input:
    """Stereo pairs of one input with what is known of their truth."""

    label: str
    pairs: list[Pair]
    camera: RectifiedCamera
    #: Per pair, the true inverse depth of the left image (1/m), if known.
    inv_depths: list[NDArray[np.float32]] | None = None


@dataclass(frozen=True)
class SpeedRow:
    """Median costs of one input (CPU milliseconds; counts per left image)."""

    label: str
    strong: float
    weak: float
    pyramid: float
    detect: float
    select: float
    orient: float
    describe: float
    extract_left_cpu: float
    extract_right_cpu: float
    match_cpu: float
    frontend_wall: float
    n_kp: float
    matched: float

    @property
    def total_cpu(self) -> float:
        return self.extract_left_cpu + self.extract_right_cpu + self.match_cpu


@dataclass(frozen=True)
class AccuracyRow:
    """Stereo accuracy against the true disparity, pooled over frames."""

    label: str
    median_abs_err_px: float
    wrong_pct: float
    matched_pct: float
    n_matches: int


def recording_pairs(path: Path, n: int) -> tuple[list[Pair], RectifiedCamera]:
    """``n`` rectified pairs spread over the recording at ``path``, and its camera."""
    src = open_replay(path)
    rect = Rectifier(src.calibration)
    step = max(1, len(src) // n)
    pairs = []
    for i in range(0, min(len(src), n * step), step):
        f = rect.rectify(src[i])
        pairs.append((f.left, f.right))
    return pairs, rect.camera


def _sensor(image: NDArray[np.float32], noisy: bool, seed: list[int]) -> GrayImage:
    """``image`` through the camera-like sensor: blur, then noise when ``noisy``."""
    rng = np.random.default_rng(seed)
    return to_uint8(image, NOISE_SIGMA if noisy else 0.0, rng, PSF_SIGMA)


def rendered_inputs(scene_name: str, preset: str, n: int) -> tuple[Input, Input]:
    """``n`` frames of a rendered scene, clean and noisy, with the true inverse depths."""
    scene = build_scene(SceneParams(scene_name, preset=preset, frames=n))
    renderer = SequenceRenderer(scene)
    clean, noisy, inv_depths = [], [], []
    for i in range(n):
        left, right = renderer.views(i)
        clean.append((_sensor(left.image, False, [i, 0]), _sensor(right.image, False, [i, 1])))
        noisy.append((_sensor(left.image, True, [i, 0]), _sensor(right.image, True, [i, 1])))
        inv_depths.append(left.inv_depth)
    name = f"{scene_name} {preset}"
    return (Input(f"{name} clean", clean, scene.camera, inv_depths),
            Input(f"{name} noisy", noisy, scene.camera, inv_depths))


def one_over_f_texture(height: int, width: int, seed: int = 0) -> NDArray[np.float32]:
    """``(height, width)`` float32 texture with a 1/f amplitude spectrum (the statistics of
    natural images), mean 128, standard deviation :data:`WALL_CONTRAST`."""
    rng = np.random.default_rng(seed)
    fy = np.fft.fftfreq(height)[:, None]
    fx = np.fft.rfftfreq(width)[None, :]
    radius = np.hypot(fx, fy)
    radius[0, 0] = 1.0
    spectrum = np.fft.rfft2(rng.standard_normal((height, width))) / radius
    spectrum[0, 0] = 0.0
    tex = np.fft.irfft2(spectrum, s=(height, width))
    return (128.0 + tex * (WALL_CONTRAST / tex.std())).astype(np.float32)


def wall_inputs(preset: str, n: int) -> tuple[Input, Input]:
    """The textured wall at ``preset``'s size, clean and noisy: ``n`` pairs, true disparity
    :data:`WALL_DISPARITY` px everywhere (right pixel ``u`` sees left pixel ``u + d``); frame
    ``i`` is frame ``i % WALL_FRAMES``'s view, so the first frames are the same for any ``n``."""
    p = PRESETS[preset]
    d = WALL_DISPARITY
    tex = one_over_f_texture(p.height, p.width + d + WALL_STEP * WALL_FRAMES)
    depth = p.fx * 0.12 / d
    camera = RectifiedCamera(p.width, p.height, p.fx, p.fx, p.cx, p.cy, 0.12)
    inv = np.full((p.height, p.width), 1.0 / depth, np.float32)
    clean, noisy = [], []
    for i in range(n):
        x = WALL_STEP * (i % WALL_FRAMES)
        left, right = tex[:, x : x + p.width], tex[:, x + d : x + d + p.width]
        clean.append((_sensor(left, False, [i, 0]), _sensor(right, False, [i, 1])))
        noisy.append((_sensor(left, True, [i, 0]), _sensor(right, True, [i, 1])))
    name = f"textured wall {preset}"
    return (Input(f"{name} clean", clean, camera, [inv] * n),
            Input(f"{name} noisy", noisy, camera, [inv] * n))


class _Timer:
    """The extractors, front end and samples of one input."""

    def __init__(self, inp: Input) -> None:
        self.inp = inp
        self.left_ex, self.right_ex = OrbExtractor(), OrbExtractor()
        self.frontend = StereoFrontend(inp.camera, parallel=True)
        self.rows: list[list[float]] = []
        self.wall: list[float] = []
        self.frontend.process(*inp.pairs[0])  # warm-up: thread start, first allocations
        self.left_ex.extract(inp.pairs[0][0])
        self.right_ex.extract(inp.pairs[0][1])

    def sample(self, i: int) -> None:
        left, right = self.inp.pairs[i]
        t0 = time.thread_time()
        kl, pl = self.left_ex.extract(left)
        t1 = time.thread_time()
        kr, pr = self.right_ex.extract(right)
        t2 = time.thread_time()
        sk = match_stereo(kl, pl, kr, pr, self.inp.camera)
        t3 = time.thread_time()
        st = self.left_ex.stats
        self.rows.append([st.strong, st.weak, st.pyramid_ms, st.detect_ms, st.select_ms,
                          st.orient_ms, st.describe_ms, (t1 - t0) * 1e3, (t2 - t1) * 1e3,
                          (t3 - t2) * 1e3, len(kl), float(sk.matched.mean()) if len(sk) else 0.0])
        w0 = time.perf_counter()
        self.frontend.process(left, right)
        self.wall.append((time.perf_counter() - w0) * 1e3)

    def row(self) -> SpeedRow:
        med = [statistics.median(r[i] for r in self.rows) for i in range(len(self.rows[0]))]
        return SpeedRow(self.inp.label, strong=med[0], weak=med[1], pyramid=med[2],
                        detect=med[3], select=med[4], orient=med[5], describe=med[6],
                        extract_left_cpu=med[7], extract_right_cpu=med[8], match_cpu=med[9],
                        frontend_wall=statistics.median(self.wall), n_kp=med[10],
                        matched=med[11])


def measure_speeds(inputs: Sequence[Input], repeats: int = 2) -> list[SpeedRow]:
    """Median per-stage costs of the front end over each input, one row per input.

    The inputs are measured INTERLEAVED, frame by frame (frame ``i`` of every input, then frame
    ``i + 1``), each pair ``repeats`` times: a change of the machine's load during the run then
    disturbs every input alike, and ratios between rows (noisy / clean) stay meaningful.
    """
    timers = [_Timer(inp) for inp in inputs]
    try:
        for _ in range(repeats):
            for i in range(max(len(inp.pairs) for inp in inputs)):
                for t in timers:
                    if i < len(t.inp.pairs):
                        t.sample(i)
        return [t.row() for t in timers]
    finally:
        for t in timers:
            t.frontend.close()


def measure_speed(inp: Input, repeats: int = 2) -> SpeedRow:
    """:func:`measure_speeds` of one input."""
    return measure_speeds([inp], repeats)[0]


def disparity_errors(sk: StereoKeypoints, inv_depth: NDArray[np.float32],
                     camera: RectifiedCamera) -> tuple[NDArray[np.float64], NDArray[np.int32]]:
    """Disparity error (px) of each matched keypoint against ``fx * b * inv_depth``, and octaves.

    Keypoints whose 3x3 neighbourhood spans a depth edge (inverse depth varying by more than
    5 %) are left out: their true disparity is not defined to a pixel.
    """
    m = sk.matched
    xy = sk.left.xy[m]
    xi = np.clip(np.rint(xy[:, 0]).astype(np.intp), 1, inv_depth.shape[1] - 2)
    yi = np.clip(np.rint(xy[:, 1]).astype(np.intp), 1, inv_depth.shape[0] - 2)
    near = np.stack([inv_depth[yi + dy, xi + dx] for dy in (-1, 0, 1) for dx in (-1, 0, 1)])
    centre = near[4]
    smooth = (centre > 0) & (near.max(axis=0) - near.min(axis=0) <= 0.05 * centre)
    # True disparity at the exact sub-pixel position: bilinear in the inverse depth.
    truth = camera.bf * cv2.remap(inv_depth, xy[:, 0:1].copy(), xy[:, 1:2].copy(),
                                  cv2.INTER_LINEAR)[:, 0]
    disp = xy[:, 0].astype(np.float64) - sk.u_right[m]
    return (disp - truth)[smooth], sk.left.octave[m][smooth]


def measure_accuracy(inp: Input) -> AccuracyRow:
    """Stereo accuracy of the front end over ``inp`` (which must carry true inverse depths)."""
    if inp.inv_depths is None:
        raise ValueError(f"{inp.label}: no true depth to measure the accuracy against")
    errs, octs, matched = [], [], []
    with StereoFrontend(inp.camera, parallel=False) as frontend:
        for (left, right), inv in zip(inp.pairs, inp.inv_depths, strict=True):
            sk = frontend.process(left, right).stereo
            e, o = disparity_errors(sk, inv, inp.camera)
            errs.append(e)
            octs.append(o)
            matched.append(float(sk.matched.mean()))
    err, octave = np.concatenate(errs), np.concatenate(octs)
    wrong = np.abs(err) > LEVEL_SCALE[octave]
    return AccuracyRow(inp.label, float(np.median(np.abs(err))), 100.0 * float(wrong.mean()),
                       100.0 * statistics.median(matched), int(err.size))


def speed_table(rows: Sequence[SpeedRow]) -> str:
    """Markdown table of speed rows (CPU ms of the left image's stages, then totals)."""
    out = ["| input | FAST strong | FAST weak | keypoints | pyramid | FAST | select | orient "
           "| describe | extract left | extract right | match | total CPU | frontend wall "
           "| matched |",
           "|---|" + "---:|" * 14]
    out += [f"| {r.label} | {r.strong:.0f} | {r.weak:.0f} | {r.n_kp:.0f} | {r.pyramid:.2f} | "
            f"{r.detect:.2f} | {r.select:.2f} | {r.orient:.2f} | {r.describe:.2f} | "
            f"{r.extract_left_cpu:.2f} | {r.extract_right_cpu:.2f} | {r.match_cpu:.2f} | "
            f"{r.total_cpu:.2f} | {r.frontend_wall:.2f} | {100 * r.matched:.0f} % |"
            for r in rows]
    return "\n".join(out)


def noise_table(rows: Sequence[SpeedRow]) -> str:
    """Noisy / clean ratios of the extraction (both images' CPU) and of the candidates."""
    by_label = {r.label: r for r in rows}
    out = ["| input | extraction CPU clean ms | noisy ms | noisy / clean | candidates noisy / "
           "clean |", "|---|---:|---:|---:|---:|"]
    for label, noisy in by_label.items():
        if not label.endswith(" noisy"):
            continue
        clean = by_label.get(label[: -len(" noisy")] + " clean")
        if clean is None:
            continue
        c = clean.extract_left_cpu + clean.extract_right_cpu
        n = noisy.extract_left_cpu + noisy.extract_right_cpu
        cand = (noisy.strong + noisy.weak) / max(clean.strong + clean.weak, 1.0)
        out.append(f"| {label[: -len(' noisy')]} | {c:.2f} | {n:.2f} | {n / c:.2f} | "
                   f"{cand:.2f} |")
    return "\n".join(out)


def accuracy_table(rows: Sequence[AccuracyRow]) -> str:
    """Markdown table of accuracy rows."""
    out = ["| input | median abs disparity error px | wrong (> 1 level px) | matched | matches |",
           "|---|---:|---:|---:|---:|"]
    out += [f"| {r.label} | {r.median_abs_err_px:.3f} | {r.wrong_pct:.2f} % | "
            f"{r.matched_pct:.0f} % | {r.n_matches} |" for r in rows]
    return "\n".join(out)


def run(args: argparse.Namespace, say: Callable[[str], None]) -> None:
    """Measure and report through ``say`` (one Markdown block per table)."""
    cv2.setNumThreads(args.cv_threads)
    limit_blas_threads()  # as the runtime does (edge.native_tuning)
    keep_freed_memory()
    inputs: list[Input] = []
    for preset in ("752x480", "1280x720"):
        inputs += rendered_inputs(args.scene, preset, args.frames)
        inputs += wall_inputs(preset, args.frames)
    rec_pairs, rec_cam = recording_pairs(Path(args.recording), args.frames)
    rec = Input(f"{Path(args.recording).name} 752x480 (recording, JPEG)", rec_pairs, rec_cam)
    say(f"cv2 threads: {args.cv_threads}; {args.frames} frames per input; medians; CPU ms "
        "per thread; FAST counts and stage times of the left image\n")
    rows = measure_speeds([*inputs, rec])
    say(speed_table(rows))
    say("")
    say(noise_table(rows))
    say("")
    say(accuracy_table([measure_accuracy(inp) for inp in inputs]))


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.frontend_speed",
                                     description=__doc__.split("\n\n")[0] if __doc__ else None)
    parser.add_argument("--frames", type=int, default=10, help="frames per input (default 10)")
    parser.add_argument("--recording", default="recordings/easy_dragon",
                        help="752x480 recording to time (default recordings/easy_dragon)")
    parser.add_argument("--scene", default="easy_dragon",
                        help="scene rendered at 752x480 and 1280x720 (default easy_dragon)")
    parser.add_argument("--cv-threads", type=int, default=1,
                        help="cv2.setNumThreads (default 1: per-thread CPU is then exact)")
    args = parser.parse_args(argv)
    run(args, print)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
