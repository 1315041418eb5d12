"""The Python side of scripts/bench-peers.sh.

    python scripts/bench_peers.py opencv DIR [REPEATS]
    python scripts/bench_peers.py smoothing LAYOUT SWEEP.csv...
    python scripts/bench_peers.py report OUT.json OUT.md RESULTS.jsonl

`opencv`: the same frames as the package's extractor (written once by
`cargo run --release --example bench_peers -- frames DIR`), two OpenCV pipelines, with one
thread and with all threads.

Prints one JSON object per pipeline and thread count (a line each):

- canny: GaussianBlur 5x5, Canny(50, 150), findNonZero, the usual first try. Canny gives
  pixels, not one edge: each column's edge is taken as its Canny pixel nearest the true edge
  (an association OpenCV does not do, given for free, so its accuracy is a best case);
- sobel_subpixel: GaussianBlur 5x5, Sobel across the edge (d/dv, the edge runs along the image
  columns' crossing, u), per column the row of the strongest gradient and a parabola through it
  and its two neighbours: a sub-pixel edge without knowing where the edge is.

Times are per frame (median over REPEATS passes over all frames, with their range); the
accuracy is the error across the edge on the table, |v - v_true| times the size of a pixel step
there (mm), over every column truth.json scores.

`smoothing`: the sweep.csv of each run of `edge_servo sweep --grid paper` on one layout, one
JSON object per method and setting: the metrics and the planning time per cycle.
"""

import csv
import json
import pathlib
import statistics
import sys
import time

import cv2
import numpy as np


def load(directory):
    truth = json.loads((directory / "truth.json").read_text())
    images = []
    for frame in truth["frames"]:
        img = cv2.imread(str(directory / frame["file"]), cv2.IMREAD_UNCHANGED)
        if img is None or img.shape != (truth["height"], truth["width"]):
            raise SystemExit(f"{frame['file']}: not a {truth['width']} x {truth['height']} image")
        images.append(img)
    columns = [np.array(f["columns_u_v_mm_per_px"], dtype=np.float64) for f in truth["frames"]]
    return images, columns


def canny(img):
    edges = cv2.Canny(cv2.GaussianBlur(img, (5, 5), 0), 50, 150)
    return cv2.findNonZero(edges)


def canny_errors(found, cols):
    """Per scored column: the Canny pixel nearest the true edge (a best case)."""
    errors = []
    if found is None:
        return [np.inf] * len(cols)
    pts = found.reshape(-1, 2)
    by_u = {}
    for u, v in pts:
        by_u.setdefault(int(u), []).append(v)
    for u, v_true, mm in cols:
        vs = by_u.get(int(u))
        if not vs:
            errors.append(np.inf)
            continue
        errors.append(min(abs(v - v_true) for v in vs) * mm)
    return errors


def sobel_subpixel(img):
    g = cv2.Sobel(cv2.GaussianBlur(img, (5, 5), 0), cv2.CV_32F, 0, 1, ksize=3)
    a = np.abs(g)
    rows = a.shape[0]
    v = np.argmax(a[1:-1, :], axis=0) + 1
    u = np.arange(a.shape[1])
    y0, y1, y2 = a[v - 1, u], a[v, u], a[v + 1, u]
    den = y0 - 2.0 * y1 + y2
    with np.errstate(divide="ignore", invalid="ignore"):
        off = np.where(np.abs(den) > 1e-9, 0.5 * (y0 - y2) / den, 0.0)
    return np.clip(v + off, 0, rows - 1)


def sobel_errors(found, cols):
    u = cols[:, 0].astype(int)
    return list(np.abs(found[u] - cols[:, 1]) * cols[:, 2])


def run(name, fn, score, images, columns, threads, repeats):
    cv2.setNumThreads(threads)
    per_frame = []
    for _ in range(repeats):
        start = time.perf_counter()
        for img in images:
            fn(img)
        per_frame.append((time.perf_counter() - start) * 1e3 / len(images))
    errors = []
    for img, cols in zip(images, columns, strict=True):
        errors.extend(score(fn(img), cols))
    e = np.array(errors)
    found = np.isfinite(e)
    ef = np.sort(e[found])
    per_frame.sort()
    return {
        "name": name,
        "threads": threads if threads > 0 else cv2.getNumThreads(),
        "frames": len(images),
        "repeats": repeats,
        "ms_per_frame_median": per_frame[len(per_frame) // 2],
        "ms_per_frame_min": per_frame[0],
        "ms_per_frame_max": per_frame[-1],
        "points": int(found.sum()),
        "columns_without_an_edge": int((~found).sum()),
        "x_error_rms_mm": float(np.sqrt(np.mean(ef ** 2))) if len(ef) else None,
        "x_error_p99_mm": float(ef[int(round((len(ef) - 1) * 0.99))]) if len(ef) else None,
        "x_error_max_mm": float(ef[-1]) if len(ef) else None,
    }


def opencv(directory, repeats):
    images, columns = load(directory)
    default_threads = cv2.getNumThreads()
    for threads in (1, default_threads):
        for name, fn, score in (
            ("opencv_canny", canny, canny_errors),
            ("opencv_sobel_subpixel", sobel_subpixel, sobel_errors),
        ):
            result = run(name, fn, score, images, columns, threads, repeats)
            result["opencv"] = cv2.__version__
            print(json.dumps(result), flush=True)


def smoothing(layout, csvs):
    """One layout's `sweep --grid paper` runs: the metrics (the same in every run, the
    simulation is deterministic) and the planning time per cycle, median over the runs."""
    runs = []
    for path in csvs:
        with open(path, newline="") as f:
            runs.append(list(csv.DictReader(f)))
    for i, row in enumerate(runs[0]):
        median = [float(r[i]["planning_us_median"]) for r in runs]
        p99 = [float(r[i]["planning_us_p99"]) for r in runs]
        print(json.dumps({
            "kind": "smoothing", "layout": layout, "runs": len(runs), "method": row["method"],
            "D": float(row["D_s"]), "M": float(row["M_s2"]),
            "mean_edge_distance_actual_mm": float(row["mean_edge_distance_actual_m"]) * 1e3,
            "max_edge_distance_actual_mm": float(row["max_edge_distance_actual_m"]) * 1e3,
            "peak_accel_x_mps2": float(row["peak_cartesian_accel_desired_x_mps2"]),
            "accel_limit_hits": int(row["accel_limit_hits"]),
            "lag_ms": float(row["lag_s"]) * 1e3,
            "planning_us_median": statistics.median(median),
            "planning_us_median_range": [min(median), max(median)],
            "planning_us_p99": statistics.median(p99),
        }), flush=True)


def fmt(x, digits=3):
    return "-" if x is None else f"{x:.{digits}g}"


def report(out_json, out_md, results):
    """The table of one run: every figure beside its ratio to ours, measured in the same run."""
    lines = [json.loads(line) for line in pathlib.Path(results).read_text().splitlines() if line]
    meta = next(r for r in lines if r.get("kind") == "machine")
    edges = [r for r in lines if r.get("kind") == "edge"]
    sims = [r for r in lines if r.get("kind") == "simulate"]
    smooth = [r for r in lines if r.get("kind") == "smoothing"]
    dds = [r for r in lines if r.get("kind") == "dds"]
    records = [r for r in lines if r.get("kind") == "record"]
    ours = next(r for r in edges if r["name"] == "edge_servo")
    md = [
        "# Measured against the peers, in one run",
        "",
        f"{meta['date']}, {meta['machine']}; load average before {meta['load_before']}, "
        f"after {meta['load_after']}. Written by `scripts/bench-peers.sh`.",
        "",
        f"## Edge extraction: {ours['frames']} rendered 640 x 480 frames of figure1.yaml, "
        f"{ours['repeats']} passes each",
        "",
        "Time per frame: median of the passes (range). Accuracy: the error across the edge on "
        "the table against the true edge, over every scored column (mm). Canny's edge per "
        "column is its pixel nearest the true edge, an association given for free.",
        "",
        "| pipeline | threads | ms per frame | / ours | x error RMS | p99 | max | points |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in edges:
        md.append(
            f"| {r['name']} | {r['threads']} | {fmt(r['ms_per_frame_median'])} "
            f"({fmt(r['ms_per_frame_min'])} to {fmt(r['ms_per_frame_max'])}) | "
            f"{r['ms_per_frame_median'] / ours['ms_per_frame_median']:.1f} | "
            f"{fmt(r['x_error_rms_mm'])} | {fmt(r['x_error_p99_mm'])} | "
            f"{fmt(r['x_error_max_mm'])} | {r['points']} |"
        )
    if smooth:
        md += [
            "",
            f"## The smoothing against Ruckig: `sweep --grid paper` on each layout, "
            f"{smooth[0]['runs']} runs",
            "",
            "The same cell, limits and guard for every method; ruckig plans towards the sensed "
            "edge of the current step (`src/ruckig_tracking.rs`). Distances of the actual path "
            "to the true edge; planning: one cycle of impedance_trajectory (smoothing, guard, IK "
            "of the preview), median over the cycles, median (range) over the runs; ratios to "
            "modified D=0.06 M=0.001 on the same layout.",
            "",
            "| layout | method | D [s] | M [s^2] | mean [mm] | / modified | max [mm] | peak accel. x "
            "[m/s^2] | limit hits | lag [ms] | planning [µs/cycle] | / modified | p99 [µs] |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in smooth:
            ours = next(o for o in smooth if o["layout"] == r["layout"]
                        and o["method"] == "modified" and o["D"] == 0.06)
            named = r["method"] in ("explicit", "ruckig")
            lo, hi = r["planning_us_median_range"]
            md.append(
                f"| {r['layout']} | {r['method']} | {'-' if named else r['D']} | "
                f"{'-' if named else r['M']} | {r['mean_edge_distance_actual_mm']:.2f} | "
                f"{r['mean_edge_distance_actual_mm'] / ours['mean_edge_distance_actual_mm']:.2f} | "
                f"{r['max_edge_distance_actual_mm']:.1f} | {r['peak_accel_x_mps2']:.2f} | "
                f"{r['accel_limit_hits']} | {r['lag_ms']:.0f} | {r['planning_us_median']:.0f} "
                f"({lo:.0f} to {hi:.0f}) | "
                f"{r['planning_us_median'] / ours['planning_us_median']:.2f} | "
                f"{r['planning_us_p99']:.0f} |"
            )
    if dds:
        names = {"rust": "Rust", "rclpy": "rclpy"}
        md += [
            "",
            f"## DDS round trips, {dds[0]['count']} each",
            "",
            "One message out and back, the next sent 5 ms after the return; on one host, rclpy "
            "with the package's Fast DDS profile; median and 99th percentile of the round "
            "trip, the ratio of the median to Rust -> Rust's.",
            "",
            "| message | pinger -> echo | median [ms] | p99 [ms] | / Rust -> Rust | lost |",
            "|---|---|---|---|---|---|",
        ]
        for r in dds:
            r["rtt_median_ms"] = statistics.median(r["rtt_ms"]) if r["rtt_ms"] else None
            ordered = sorted(r["rtt_ms"])
            r["rtt_p99_ms"] = ordered[round(0.99 * (len(ordered) - 1))] if ordered else None
        for r in dds:
            base = next(b for b in dds if b["type"] == r["type"] and b["pinger"] == "rust"
                        and b["echo"] == "rust")
            ratio = ("-" if not (r["rtt_median_ms"] and base["rtt_median_ms"]) else
                     f"{r['rtt_median_ms'] / base['rtt_median_ms']:.2f}")
            what = ("640 x 480 mono8 Image" if r["type"] == "image"
                    else "JointTrajectory, 16 points")
            md.append(
                f"| {what} | {names[r['pinger']]} -> {names[r['echo']]} | "
                f"{fmt(r['rtt_median_ms'])} | {fmt(r['rtt_p99_ms'])} | {ratio} | "
                f"{r['lost']} of {r['count']} |"
            )
    if sims:
        s = sims[0]
        md += [
            "",
            f"## `simulate` with its bag and without, {s['runs']} runs each, interleaved",
            "",
            "| | times real time, median | range |",
            "|---|---|---|",
            f"| with its bag | {fmt(s['bag_median'])} | {fmt(min(s['bag']))} to "
            f"{fmt(max(s['bag']))} |",
            f"| `--no-bag` | {fmt(s['no_bag_median'])} | {fmt(min(s['no_bag']))} to "
            f"{fmt(max(s['no_bag']))} |",
            f"| with / without | {s['bag_median'] / s['no_bag_median']:.2f} | |",
        ]
    if records:
        md += [
            "",
            f"## `edge_servo record` against rosbags' writer, each alone on the same stream, "
            f"{len(records) // 4} runs each, interleaved",
            "",
            "A stream of 640 x 480 mono8 images for 10 s from `bench_dds stream` (RustDDS, best "
            "effort); the recorder is `edge_servo record` or scripts/bench_record.py (rclpy, "
            "raw=True, rosbags' Writer, rosbag2 version 9 on MCAP). CPU: the recorder "
            "process's user and system time while the stream ran; medians (range) over the runs.",
            "",
            "| stream | recorder | recorded of sent, median (range) | CPU [s] per 1000 images "
            "| / edge_servo | written [MB/s] |",
            "|---|---|---|---|---|---|",
        ]
        summary = {}
        for rate in sorted({r["rate_hz"] for r in records}):
            for recorder in ("edge_servo", "rosbags"):
                runs = [r for r in records if r["rate_hz"] == rate and r["recorder"] == recorder]
                share = [r["recorded"] / r["stream"]["sent"] for r in runs]
                cpu = [r["cpu_s"] / max(r["recorded"], 1) * 1e3 for r in runs]
                mbs = [r["bag_bytes"] / r["stream"]["seconds"] / 1e6 for r in runs]
                summary[(rate, recorder)] = (share, cpu, mbs)
            for recorder in ("edge_servo", "rosbags"):
                share, cpu, mbs = summary[(rate, recorder)]
                ours = statistics.median(summary[(rate, "edge_servo")][1])
                md.append(
                    f"| {rate:g} Hz, {rate * 0.3072:.0f} MB/s | {recorder} | "
                    f"{statistics.median(share):.3f} ({min(share):.3f} to {max(share):.3f}) | "
                    f"{statistics.median(cpu):.2f} ({min(cpu):.2f} to {max(cpu):.2f}) | "
                    f"{statistics.median(cpu) / ours:.2f} | {statistics.median(mbs):.1f} |"
                )
    pathlib.Path(out_md).write_text("\n".join(md) + "\n")
    pathlib.Path(out_json).write_text(json.dumps(
        {"machine": meta, "edge_extraction": edges, "smoothing": smooth, "dds": dds,
         "simulate_bag": sims, "record": records},
        indent=1))
    print("\n".join(md))


def main():
    if len(sys.argv) >= 3 and sys.argv[1] == "opencv":
        opencv(pathlib.Path(sys.argv[2]), int(sys.argv[3]) if len(sys.argv) > 3 else 5)
    elif len(sys.argv) >= 4 and sys.argv[1] == "smoothing":
        smoothing(sys.argv[2], sys.argv[3:])
    elif len(sys.argv) == 5 and sys.argv[1] == "report":
        report(*sys.argv[2:])
    else:
        raise SystemExit(__doc__)


if __name__ == "__main__":
    main()
