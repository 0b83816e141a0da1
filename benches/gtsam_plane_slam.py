#!/usr/bin/env python3
"""Solve the factor graphs exported by `plane-slam` (export_graphs = true,
one JSON object per submap update in factor_graphs.jsonl) with GTSAM's
Levenberg-Marquardt, and compare time and final error with ours.

Two GTSAM set-ups per update:
- `gtsam-same`: exactly our graph. Poses are Pose3; an S^3 plane is held in
  a Rot3 through its unit quaternion (pi and -pi are the same plane, q and
  -q the same rotation, and Rot3's retraction R Exp(w) is the quaternion
  step q * Exp(w/2), so this is our manifold up to a factor 2 in the
  tangent). Every factor is a gtsam.CustomFactor whose error is our residual
  (numpy port of factor.rs) with central-difference Jacobians, and the same
  diagonal sigmas and Huber kernel: graph.error() is our graph error. The
  callbacks run in Python, so this measures GTSAM's LM driving Python
  factors, not GTSAM's C++ factor speed.
- `gtsam-native`: the nearest graph made of GTSAM's own C++ factors: Prior
  and Between on Pose3, OrientedPlane3Factor with planes as world landmarks
  (initialised from the exported start), no structural and no Doppler
  translation factors (GTSAM has neither built in) and no robust kernel (its Python binding of
  OrientedPlane3Factor takes a Gaussian noise model only). Its error uses GTSAM's plane metric, so only its time
  is comparable, as a reference for compiled factors on a graph of that size.

usage: python3 benches/gtsam_plane_slam.py out/plane_slam/factor_graphs.jsonl [--json FILE] [--native-only]
(--native-only skips the slow Python-factor solve; the native solve is the
median of 7)
"""

import json
import sys
import time

import gtsam
import numpy as np


def skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def quat_mul(q, p):
    """(x, y, z, w) quaternion product."""
    qv, qw, pv, pw = q[:3], q[3], p[:3], p[3]
    return np.concatenate([qw * pv + pw * qv + np.cross(qv, pv), [qw * pw - qv @ pv]])


def s3_log(e):
    v, w = e[:3], e[3]
    s = np.linalg.norm(v)
    if s < 1e-12:
        return v / w
    return np.arctan2(s, w) / s * v


def so3_log(r):
    return gtsam.Rot3.Logmap(gtsam.Rot3(r))


def pose_of(a):
    x, y, z, qx, qy, qz, qw = a
    return gtsam.Pose3(gtsam.Rot3.Quaternion(qw, qx, qy, qz), np.array([x, y, z]))


def plane_of(rot):
    q = rot.toQuaternion()
    return np.array([q.x(), q.y(), q.z(), q.w()])


def rot_of_plane(pi):
    pi = np.asarray(pi) / np.linalg.norm(pi)
    return gtsam.Rot3.Quaternion(pi[3], pi[0], pi[1], pi[2])


def residual(f, P, L):
    """Our residual of factor f given poses P (key -> Pose3) and planes L."""
    t = f["type"]
    if t == "prior":
        p0, p = pose_of(f["prior"]), P(f["pose"])
        r0t = p0.rotation().matrix().T
        return np.concatenate([r0t @ (p.translation() - p0.translation()), so3_log(r0t @ p.rotation().matrix())])
    if t == "odometry":
        z, ti, tj = pose_of(f["measured"]), P(f["from"]), P(f["to"])
        rz, ri, rj = z.rotation().matrix(), ti.rotation().matrix(), tj.rotation().matrix()
        rt = rz.T @ (ri.T @ (tj.translation() - ti.translation()) - z.translation())
        return np.concatenate([rt, so3_log(rz.T @ ri.T @ rj)])
    if t == "doppler":
        ti, tj = P(f["from"]), P(f["to"])
        w = np.asarray(f["sqrt_information"], dtype=float).reshape(3, 3)
        local = ti.rotation().matrix().T @ (tj.translation() - ti.translation())
        return w @ (local - np.asarray(f["measured"], dtype=float))
    if t == "plane":
        pib = L(f["plane"])
        if f["base"] == f["pose"]:
            pred = pib
        else:
            tbc = P(f["base"]).between(P(f["pose"]))
            r, tr = tbc.rotation().matrix(), tbc.translation()
            n = pib[:3]
            pred = np.concatenate([r.T @ n, [tr @ n + pib[3]]])
        p = pred / np.linalg.norm(pred)
        m = np.asarray(f["measured"])
        if p @ m < 0:
            m = -m
        conj = np.array([-p[0], -p[1], -p[2], p[3]])
        return s3_log(quat_mul(conj, m))
    (ja, ba), (jb, bb) = f["a"], f["b"]
    n1 = L(ja)[:3] / np.linalg.norm(L(ja)[:3])
    n2 = L(jb)[:3] / np.linalg.norm(L(jb)[:3])
    m = P(ba).rotation().matrix().T @ P(bb).rotation().matrix() @ n2
    if t == "perpendicular":
        return np.array([n1 @ m])
    return np.cross(n1, m)


def pose_key(i):
    return gtsam.symbol("x", i)


def plane_key(j):
    return gtsam.symbol("p", j)


def factor_keys(f):
    t = f["type"]
    if t == "prior":
        return [pose_key(f["pose"])], []
    if t in ("odometry", "doppler"):
        return [pose_key(f["from"]), pose_key(f["to"])], []
    if t == "plane":
        ps = [] if f["base"] == f["pose"] else sorted({f["base"], f["pose"]})
        return [pose_key(i) for i in ps], [plane_key(f["plane"])]
    return [pose_key(i) for i in sorted({f["a"][1], f["b"][1]})], [plane_key(j) for j in sorted({f["a"][0], f["b"][0]})]


def noise(f):
    base = gtsam.noiseModel.Diagonal.Sigmas(np.asarray(f["sigmas"], dtype=float))
    k = f["kernel"]
    if k["kind"] == "huber":
        return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(k["k"]), base)
    if k["kind"] == "cauchy":
        return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Cauchy.Create(k["k"]), base)
    return base


def custom_factor(f):
    pkeys, lkeys = factor_keys(f)
    keys = pkeys + lkeys
    h = 1e-6

    def error(this, values, jacobians):
        def evaluate(vals):
            return residual(f, lambda i: vals.atPose3(pose_key(i)), lambda j: plane_of(vals.atRot3(plane_key(j))))

        r = evaluate(values)
        if jacobians is not None:
            for n, key in enumerate(keys):
                is_pose = key in pkeys
                x = values.atPose3(key) if is_pose else values.atRot3(key)
                dim = 6 if is_pose else 3
                j = np.zeros((len(r), dim))
                for c in range(dim):
                    d = np.zeros(dim)
                    d[c] = h
                    vp, vm = gtsam.Values(values), gtsam.Values(values)
                    vp.update(key, x.retract(d))
                    vm.update(key, x.retract(-d))
                    j[:, c] = (evaluate(vp) - evaluate(vm)) / (2 * h)
                jacobians[n] = j
        return r

    return gtsam.CustomFactor(noise(f), keys, error)


def lm_params():
    p = gtsam.LevenbergMarquardtParams()
    p.setRelativeErrorTol(1e-6)
    p.setAbsoluteErrorTol(1e-10)
    p.setMaxIterations(50)
    return p


def solve_same(g):
    graph = gtsam.NonlinearFactorGraph()
    for f in g["factors"]:
        graph.add(custom_factor(f))
    v = gtsam.Values()
    for i, p in enumerate(g["poses"]):
        v.insert(pose_key(i), pose_of(p))
    for j, pi in enumerate(g["planes"]):
        v.insert(plane_key(j), rot_of_plane(pi))
    start = time.perf_counter()
    opt = gtsam.LevenbergMarquardtOptimizer(graph, v, lm_params())
    result = opt.optimize()
    seconds = time.perf_counter() - start
    return seconds, graph.error(v), graph.error(result), opt.iterations()


def solve_native(g):
    graph = gtsam.NonlinearFactorGraph()
    v = gtsam.Values()
    poses = [pose_of(p) for p in g["poses"]]
    base = {}
    for f in g["factors"]:
        if f["type"] == "plane" and f["base"] == f["pose"]:
            base[f["plane"]] = f["base"]
    for i, p in enumerate(poses):
        v.insert(pose_key(i), p)
    for j, pi in enumerate(g["planes"]):
        pi = np.asarray(pi)
        n, d = pi[:3], pi[3]
        s = np.linalg.norm(n)
        local = gtsam.OrientedPlane3(gtsam.Unit3(n / s), d / s)
        # Into the world: the inverse of the base pose.
        v.insert(plane_key(j), local.transform(poses[base.get(j, 0)].inverse()))
    for f in g["factors"]:
        t = f["type"]
        sig = np.asarray(f["sigmas"], dtype=float)
        if t == "prior":
            graph.add(gtsam.PriorFactorPose3(pose_key(f["pose"]), pose_of(f["prior"]), gtsam.noiseModel.Diagonal.Sigmas(np.concatenate([sig[3:], sig[:3]]))))
        elif t == "odometry":
            graph.add(gtsam.BetweenFactorPose3(pose_key(f["from"]), pose_key(f["to"]), pose_of(f["measured"]), gtsam.noiseModel.Diagonal.Sigmas(np.concatenate([sig[3:], sig[:3]]))))
        elif t == "plane":
            m = np.asarray(f["measured"])
            s = np.linalg.norm(m[:3])
            meas = np.concatenate([m[:3] / s, [m[3] / s]])
            # The Python binding takes a Gaussian model only: no Huber here.
            nm = gtsam.noiseModel.Diagonal.Sigmas(sig)
            graph.add(gtsam.OrientedPlane3Factor(meas, nm, pose_key(f["pose"]), plane_key(f["plane"])))
    # Compiled factors take milliseconds: the median of 7 solves, as the
    # Rust bench does (the Python-factor solve above runs once).
    # thread_time: CPU time of this thread (GTSAM's wheel has no TBB: one
    # thread), robust to a machine shared with other builds.
    times, cpu = [], []
    for _ in range(7):
        start, start_cpu = time.perf_counter(), time.thread_time()
        opt = gtsam.LevenbergMarquardtOptimizer(graph, v, lm_params())
        result = opt.optimize()
        times.append(time.perf_counter() - start)
        cpu.append(time.thread_time() - start_cpu)
    seconds = sorted(times)[len(times) // 2]
    return seconds, graph.error(v), graph.error(result), opt.iterations(), sorted(cpu)[len(cpu) // 2]


def main():
    if len(sys.argv) < 2:
        print(__doc__)
        sys.exit(2)
    graphs = [json.loads(line) for line in open(sys.argv[1]) if line.strip()]
    rows = []
    for g in graphs:
        same = solve_same(g) if "--native-only" not in sys.argv else (float("nan"),) * 4
        native = solve_native(g)
        ours = g["ours"]
        rows.append({
            "update": g["update"], "poses": len(g["poses"]), "planes": len(g["planes"]), "factors": len(g["factors"]),
            "ours_ms": 1e3 * ours["seconds"], "ours_initial_error": ours["initial_error"], "ours_final_error": ours["final_error"], "ours_iterations": ours["iterations"],
            "gtsam_same_ms": 1e3 * same[0], "gtsam_same_initial_error": same[1], "gtsam_same_final_error": same[2], "gtsam_same_iterations": same[3],
            "gtsam_native_ms": 1e3 * native[0], "gtsam_native_cpu_ms": 1e3 * native[4], "gtsam_native_iterations": native[3],
        })
        r = rows[-1]
        print(f"update {r['update']:3d}: {r['poses']:3d} poses {r['planes']:3d} planes {r['factors']:4d} factors | "
              f"ours {r['ours_ms']:8.2f} ms err {r['ours_final_error']:10.4f} ({r['ours_iterations']} it) | "
              f"gtsam-same {r['gtsam_same_ms']:8.2f} ms err {r['gtsam_same_final_error']:10.4f} ({r['gtsam_same_iterations']} it) "
              f"start {r['gtsam_same_initial_error']:10.4f} vs ours {r['ours_initial_error']:10.4f} | "
              f"gtsam-native {r['gtsam_native_ms']:7.2f} ms (cpu {r['gtsam_native_cpu_ms']:6.2f}) ({r['gtsam_native_iterations']} it)")
    tot = lambda k: sum(r[k] for r in rows)
    print(f"total: ours {tot('ours_ms'):.1f} ms, gtsam-same {tot('gtsam_same_ms'):.1f} ms, gtsam-native {tot('gtsam_native_ms'):.1f} ms wall, {tot('gtsam_native_cpu_ms'):.1f} ms thread CPU over {len(rows)} updates")
    if "--json" in sys.argv:
        with open(sys.argv[sys.argv.index("--json") + 1], "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
