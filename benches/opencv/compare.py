"""OpenCV side of the comparison (see run.sh): times cv2.phaseCorrelate and cv2.matchTemplate
on the inputs exported by the Rust `opencv_export` bench, one thread, and prints them next to
the Rust timings of the same run (thread CPU time and wall time, median of the runs)."""

import argparse
import json
import os
import sys
import time

import cv2
import numpy as np


def median_ms(fn, runs):
    for _ in range(3):
        fn()
    cpu, wall = [], []
    for _ in range(runs):
        c0, w0 = time.thread_time(), time.perf_counter()
        fn()
        cpu.append((time.thread_time() - c0) * 1e3)
        wall.append((time.perf_counter() - w0) * 1e3)
    return float(np.median(cpu)), float(np.median(wall))


def load(d, name):
    path = os.path.join(d, name)
    try:
        return np.load(path)
    except (OSError, ValueError) as e:
        sys.exit(f"compare.py: cannot read {path}: {e}")


def phase_correlate_sign():
    """cv2.phaseCorrelate's sign convention, measured: +1 if it returns the (x, y) shift of the
    second image's content relative to the first, -1 otherwise."""
    rng = np.random.default_rng(1)
    a = cv2.GaussianBlur(rng.standard_normal((128, 128)).astype(np.float32), (5, 5), 1.0)
    b = np.roll(a, (3, -2), axis=(0, 1))  # content moves +3 rows, -2 cols
    (x, y), _ = cv2.phaseCorrelate(a, b)
    return 1.0 if (y > 0 and x < 0) else -1.0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    d = args.dir
    with open(os.path.join(d, "rust.json")) as f:
        rust = json.load(f)

    rows = []  # (operation, rust (cpu, wall), opencv (cpu, wall), note)

    # Registration.
    a = load(d, "reg_a.npy")
    b = load(d, "reg_b.npy")
    win = load(d, "reg_window.npy")
    sign = phase_correlate_sign()
    notes = {}
    for dtype in (np.float32, np.float64):
        a_, b_, w_ = a.astype(dtype), b.astype(dtype), win.astype(dtype)
        (x, y), resp = cv2.phaseCorrelate(a_, b_, w_)
        t = median_ms(lambda: cv2.phaseCorrelate(a_, b_, w_), args.runs)
        notes[dtype.__name__] = (sign * y, sign * x, resp, t)
    r = rust["registration"]
    truth = rust["truth"]["content_shift_px"]
    est = r["default_pair"]["estimate"]["content_shift_px"]
    ocv32 = notes["float32"]
    ocv64 = notes["float64"]
    h, w = a.shape
    rows.append((f"registration pair {h}x{w}: rust default (rot+transl) vs cv2.phaseCorrelate f32",
                 (r["default_pair"]["cpu_ms"], r["default_pair"]["wall_ms"]), ocv32[3][:2]))
    rows.append((f"registration pair {h}x{w}: rust default (rot+transl) vs cv2.phaseCorrelate f64",
                 (r["default_pair"]["cpu_ms"], r["default_pair"]["wall_ms"]), ocv64[3][:2]))
    rows.append((f"registration pair {h}x{w}: rust translation only vs cv2.phaseCorrelate f32",
                 (r["translation_only_pair"]["cpu_ms"], r["translation_only_pair"]["wall_ms"]), ocv32[3][:2]))
    rows.append((f"registration pair {h}x{w}: rust accurate (rot+transl) vs cv2.phaseCorrelate f64",
                 (r["accurate_pair"]["cpu_ms"], r["accurate_pair"]["wall_ms"]), ocv64[3][:2]))
    rows.append((f"registration per new frame (streaming, rust default) vs cv2.phaseCorrelate f32",
                 (r["default_streaming"]["cpu_ms"], r["default_streaming"]["wall_ms"]), ocv32[3][:2]))

    # Template matching.
    agree = {}
    for key in ("match", "full"):
        m = rust["matching"][key]
        img = load(d, f"{key}_image.npy").astype(np.float32)
        tmpl = load(d, f"{key}_templates.npy").astype(np.float32)

        def run_all():
            out = []
            for t in tmpl:
                res = cv2.matchTemplate(img, t, cv2.TM_CCOEFF_NORMED)
                out.append(cv2.minMaxLoc(res))
            return out

        found = run_all()
        t = median_ms(run_all, max(5, (args.runs + 2) // 3))
        # For the agreement check only (not timed): restrict cv2's maxima to windows fully
        # inside the fan mask, as the Rust matcher does (min_window_coverage = 1).
        mask = load(d, f"{key}_mask.npy").astype(np.float64)
        th, tw = tmpl.shape[1], tmpl.shape[2]
        ii = np.zeros((mask.shape[0] + 1, mask.shape[1] + 1))
        ii[1:, 1:] = mask.cumsum(0).cumsum(1)
        cover = (ii[th:, tw:] - ii[:-th, tw:] - ii[th:, :-tw] + ii[:-th, :-tw]) / (th * tw)
        inside = cover >= 1.0 - 1e-6
        found = []
        for tp in tmpl:
            res = cv2.matchTemplate(img, tp, cv2.TM_CCOEFF_NORMED)
            res[~inside] = -2.0
            found.append(cv2.minMaxLoc(res))
        rows.append((f"matching {len(tmpl)} templates {tmpl.shape[1]}x{tmpl.shape[2]} on {img.shape[0]}x{img.shape[1]}"
                     f" ({m['resolution_m']*1000:.0f} mm px): rust vs cv2.matchTemplate+minMaxLoc",
                     (m["cpu_ms"], m["wall_ms"]), t))
        # Agreement of the strongest locations (both restricted to windows inside the fan).
        same = 0
        for (mn, mx, mnl, mxl), p in zip(found, m["peaks"]):
            if p is not None and abs(mxl[1] - p[0]) <= 1.5 and abs(mxl[0] - p[1]) <= 1.5:
                same += 1
        agree[key] = (same, len(tmpl))

    if args.json:
        print(json.dumps({
            "rows": [{"operation": o, "rust_cpu_ms": rc[0], "rust_wall_ms": rc[1], "opencv_cpu_ms": oc[0],
                      "opencv_wall_ms": oc[1], "opencv_over_rust_cpu": oc[0] / rc[0]} for o, rc, oc in rows],
            "registration_content_shift_px": {"truth": truth, "rust_default": est,
                                               "cv2_f32": [ocv32[0], ocv32[1]], "cv2_f64": [ocv64[0], ocv64[1]]},
            "matching_same_best_location": {k: {"same": v[0], "templates": v[1]} for k, v in agree.items()},
            "opencv_version": cv2.__version__,
        }, indent=2))
        return
    print(f"catena-perception vs OpenCV {cv2.__version__} (one thread; median of {args.runs} runs; ms)")
    print(f"{'operation':<104} {'rust cpu':>9} {'cv2 cpu':>9} {'cv2/rust':>9} {'rust wall':>10} {'cv2 wall':>9}")
    for o, rc, oc in rows:
        print(f"{o:<104} {rc[0]:9.3f} {oc[0]:9.3f} {oc[0] / rc[0]:8.2f}x {rc[1]:10.3f} {oc[1]:9.3f}")
    print()
    print(f"content shift at the fan centre, px (rows, cols): truth ({truth[0]:+.3f}, {truth[1]:+.3f})  "
          f"rust ({est[0]:+.3f}, {est[1]:+.3f}, rotation {r['default_pair']['estimate']['dtheta_deg']:+.3f} deg, "
          f"truth {rust['truth']['dtheta_deg']:+.3f})  cv2 f32 ({ocv32[0]:+.3f}, {ocv32[1]:+.3f})  "
          f"cv2 f64 ({ocv64[0]:+.3f}, {ocv64[1]:+.3f}) [cv2 estimates no rotation]")
    for k, (same, n) in agree.items():
        print(f"matching '{k}': same strongest location (within 1.5 px) for {same}/{n} templates "
              f"(both restricted to windows inside the fan; cv2 timed without that restriction)")


if __name__ == "__main__":
    main()
