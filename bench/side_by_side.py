#!/usr/bin/env python3
"""Side-by-side benchmark: biorbd's KalmanReconsMarkers vs lgekf on the same model, trajectory
and noise (issue 7, point 3; point 4 = first-frame time). Run through bench/side_by_side.sh.

    python bench/side_by_side.py --lgekf-bin target/release/side_by_side [options]

The trajectory, marker noise and biorbd runs come from the peer's own benchmark,
../shared/peers/biorbd/bench_kalman.py (imported read-only, functions used as-is): seed 0,
sum of 3 sines per DoF (rot +-0.5 rad, trans +-0.1 m), 120 Hz, 10 s; markers = biorbd FK +
N(0, sigma^2) per axis, drawn from the same generator in the same order as bench_kalman.py
(so the numbers reproduce its RESULTS.md rows). biorbd runs its whole noiseFactor grid
(bench_kalman's --sweep set) and the best one by steady-state rot RMS is kept; lgekf runs at
FilterConfig::default(). Errors: bench_kalman's q_errors (lgekf's angle differences wrapped to
(-pi, pi] first); marker error = mean distance biorbd-FK(q_est) vs true markers, for both.
Timing: median wall time per frame excluding the first; the first frame (biorbd: its 101-update
start-up; lgekf: initialize_from_markers) apart.
"""
import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile

import numpy as np

DEFAULT_PEER = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared", "peers", "biorbd"))


def load_avg():
    try:
        return "load average %.2f, %.2f, %.2f" % os.getloadavg()
    except OSError:
        return "load average n/a"


def wrap(a):
    """Wrap to (-pi, pi]."""
    w = np.mod(a + np.pi, 2 * np.pi) - np.pi
    return np.where(w <= -np.pi, w + 2 * np.pi, w)


def write_csv(path, header, rows):
    np.savetxt(path, rows, delimiter=",", header=",".join(header), comments="", fmt="%.17g")


def marker_dist_mm(bk, model, q_est, X_true, nm, k0):
    X_est = np.array([bk.markers_fk(model, q) for q in q_est])
    d = np.linalg.norm((X_est - X_true).reshape(len(q_est), nm, 3), axis=2) * 1e3
    return float(d.mean()), float(d[k0:].mean())


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--lgekf-bin", required=True, help="the built side_by_side binary (crates/experiments)")
    ap.add_argument("--peer", default=DEFAULT_PEER, help="folder of bench_kalman.py (read-only)")
    ap.add_argument("--model", default=None, help="bioMod (default: <peer>/models/fullbody3d.bioMod)")
    ap.add_argument("--sigmas", default="1,5", help="marker noise, mm per axis")
    ap.add_argument("--freq", type=float, default=120.0)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip", type=float, default=1.0, help="seconds excluded for the steady-state ('ss') metrics")
    ap.add_argument("--error-factor", type=float, default=1e-5, help="biorbd initial P = errorFactor*I (its default)")
    ap.add_argument("--keep", action="store_true", help="keep the temp dir with the CSVs")
    ap.add_argument("--json-out", default=None, help="also write all results to this JSON file")
    args = ap.parse_args()

    sys.path.insert(0, args.peer)
    import bench_kalman as bk  # noqa: E402  (the peer's benchmark, used as-is)
    import biorbd  # noqa: E402

    model_path = os.path.abspath(args.model or os.path.join(args.peer, "models", "fullbody3d.bioMod"))
    model = biorbd.Model(model_path)
    nq, nm = model.nbQ(), model.nbTechnicalMarkers()
    dofs = bk.dof_names(model)
    mnames = [n.to_string() for n in model.technicalMarkerNames()]
    fs = args.freq
    k0 = int(round(args.skip * fs))

    # Same generator, same order of draws as bench_kalman.py (defaults: amp_rot 0.5, amp_trans 0.1).
    rng = np.random.default_rng(args.seed)
    t, q_true = bk.make_trajectory(model, fs, args.duration, rng, 0.5, 0.1)
    N = len(t)
    X_true = np.array([bk.markers_fk(model, q) for q in q_true])
    print(f"biorbd {biorbd.__version__}  model {model_path}")
    print(f"nq={nq}  markers={nm}  frames={N} @ {fs:g} Hz  seed={args.seed}  ss = after {args.skip:g} s")
    print(f"start: {load_avg()}", flush=True)

    tmp = tempfile.mkdtemp(prefix="lgekf_side_by_side_")
    results = {"model": model_path, "biorbd_version": biorbd.__version__, "frames": N, "freq": fs, "sigmas": []}
    try:
        for s_mm in [float(s) for s in args.sigmas.split(",") if s]:
            noise = rng.normal(0, s_mm * 1e-3, X_true.shape)
            Y = X_true + noise
            dn = float((np.linalg.norm(noise.reshape(N, nm, 3), axis=2) * 1e3).mean())

            # ---- biorbd: its noiseFactor grid (bench_kalman --sweep set), keep the best.
            nfs = sorted(set([1e-10, (s_mm * 1e-3) ** 2] + bk.MARKER_NF_GRID))
            runs = []
            for nf in nfs:
                q_est, dts = bk.run_marker_kalman(model, Y, fs, nf, args.error_factor)
                err = bk.q_errors(model, q_true, q_est, fs, args.skip)
                mk_all, mk_ss = marker_dist_mm(bk, model, q_est, X_true, nm, k0)
                run = {"noise_factor": nf, **err, "marker_mean_dist_mm_all": mk_all,
                       "marker_mean_dist_mm_ss": mk_ss, **bk.timing_stats(dts)}
                runs.append(run)
                print(f"  biorbd sigma {s_mm:g} mm nf {nf:.0e}: rot_ss {run['rot_rms_deg_ss']:.3f} deg, "
                      f"marker_ss {mk_ss:.3f} mm, median {run['median_ms']:.3f} ms, first {run['first_frame_ms']:.0f} ms",
                      flush=True)
            best = min(runs, key=lambda r: r["rot_rms_deg_ss"])

            # ---- lgekf on the same data, right after.
            d = os.path.join(tmp, f"sigma_{s_mm:g}mm")
            os.makedirs(d)
            write_csv(os.path.join(d, "q_true.csv"), dofs, q_true)
            mcols = [f"{m}_{a}" for m in mnames for a in "xyz"]
            write_csv(os.path.join(d, "markers_noisy.csv"), mcols, Y)
            write_csv(os.path.join(d, "markers_true.csv"), mcols, X_true)
            proc = subprocess.run([args.lgekf_bin, model_path, d, repr(fs), repr(args.skip)],
                                  capture_output=True, text=True)
            if proc.returncode != 0:
                sys.stderr.write(proc.stderr)
                sys.exit(f"lgekf example failed (exit {proc.returncode})")
            lg = json.loads(proc.stdout.strip().splitlines()[-1])
            # Cross-check with the peer's own metric code: lgekf's q (biorbd dof order, wrapped).
            q_lg = np.loadtxt(os.path.join(d, "q_est_lgekf.csv"), delimiter=",", skiprows=1)
            with open(os.path.join(d, "q_est_lgekf.csv")) as f:
                hdr = f.readline().strip().split(",")
            assert hdr == dofs, "lgekf wrote a different dof order"
            rot = np.array(["Trans" not in n for n in dofs])
            q_lg_w = q_lg.copy()
            q_lg_w[:, rot] = q_true[:, rot] + wrap(q_lg[:, rot] - q_true[:, rot])
            err_py = bk.q_errors(model, q_true, q_lg_w, fs, args.skip)
            mk_all, mk_ss = marker_dist_mm(bk, model, q_lg_w, X_true, nm, k0)
            lg["py_check"] = {"rot_rms_deg_ss": err_py["rot_rms_deg_ss"], "trans_rms_mm_ss": err_py["trans_rms_mm_ss"],
                              "rot_max_deg_ss": err_py["rot_max_deg_ss"], "frame0_rot_rms_deg": err_py["frame0_rot_rms_deg"],
                              "per_dof_rms_ss": err_py["per_dof_rms_ss"]}
            lg["marker_mean_dist_mm_all"] = mk_all
            lg["marker_mean_dist_mm_ss"] = mk_ss
            print(f"  lgekf  sigma {s_mm:g} mm defaults: rot_ss {lg['rot_rms_deg_ss']:.3f} deg "
                  f"(peer q_errors: {err_py['rot_rms_deg_ss']:.3f}), marker_ss {mk_ss:.3f} mm "
                  f"(lgekf FK: {lg['marker_mean_dist_mm_ss_lgekf_fk']:.3f}), median {lg['median_ms'] * 1e3:.1f} us, "
                  f"first {lg['first_frame_ms']:.2f} ms ({lg['init']['iterations']} LM iterations)", flush=True)
            results["sigmas"].append({"sigma_mm": s_mm, "raw_noise_mean_dist_mm": dn, "biorbd_runs": runs,
                                      "biorbd_best": best, "lgekf": lg})
    finally:
        if args.keep:
            print(f"data kept in {tmp}")
        else:
            shutil.rmtree(tmp, ignore_errors=True)
    end_load = load_avg()

    # ---- table
    print(f"\nend: {end_load}\n")
    print("| sigma | filter | setting | median ms/frame (p95) | biorbd/lgekf | first frame ms | rot RMS deg (ss) "
          "| rot max deg (ss) | trans RMS mm (ss) | marker err mm (ss) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in results["sigmas"]:
        b, lg = r["biorbd_best"], r["lgekf"]
        ratio = b["median_ms"] / lg["median_ms"]
        r["ratio_median"] = ratio
        r["ratio_first_frame"] = b["first_frame_ms"] / lg["first_frame_ms"]
        s = f"{r['sigma_mm']:g} mm"
        print(f"| {s} | biorbd KalmanReconsMarkers | noiseFactor {b['noise_factor']:.0e} (best of {len(r['biorbd_runs'])}) "
              f"| {b['median_ms']:.3f} ({b['p95_ms']:.3f}) | | {b['first_frame_ms']:.1f} | {b['rot_rms_deg_ss']:.3f} "
              f"| {b['rot_max_deg_ss']:.2f} | {b['trans_rms_mm_ss']:.3f} | {b['marker_mean_dist_mm_ss']:.3f} |")
        print(f"| {s} | lgekf | FilterConfig::default() | {lg['median_ms']:.4f} ({lg['p95_ms']:.4f}) | **{ratio:.0f}x** "
              f"| {lg['first_frame_ms']:.2f} | {lg['rot_rms_deg_ss']:.3f} | {lg['rot_max_deg_ss']:.2f} "
              f"| {lg['trans_rms_mm_ss']:.3f} | {lg['marker_mean_dist_mm_ss']:.3f} |")
    print(f"\nraw marker noise (mean distance): "
          + ", ".join(f"{r['sigma_mm']:g} mm -> {r['raw_noise_mean_dist_mm']:.2f} mm" for r in results["sigmas"]))
    print("first-frame speed-up (biorbd start-up / lgekf initialize_from_markers): "
          + ", ".join(f"{r['sigma_mm']:g} mm -> {r['ratio_first_frame']:.0f}x" for r in results["sigmas"]))
    results["load_average_end"] = end_load
    if args.json_out:
        with open(args.json_out, "w") as f:
            json.dump(results, f, indent=1)
        print(f"wrote {args.json_out}")


if __name__ == "__main__":
    main()
