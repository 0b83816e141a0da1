#!/usr/bin/env python3
"""ONNX Runtime CPU peer for the nn3d benchmarks (issue 6), run side by side with ours.

Builds, with the onnx helper API:
  * the conv3d layer 1x8x128x16x128 -> 8, 3x3x3, padding 1 (0.906 GFLOP);
  * a CostRegNet-like (MVSNet) 3D U-Net 8-16-32-64 with BN + ReLU, transposed-conv upsampling with
    skip connections, a final 1-channel conv, softmax over range and soft-argmax, on 1x1x128x16x128;
and times them with ONNX Runtime's CPU engine, 2 intra-op threads. Between ORT rounds it runs our
Rust bench binaries (`cargo bench -p radarflow-nn3d --bench conv3d --bench unet`, with
RAYON_NUM_THREADS set to the same thread count), so both see the same machine load; the table at
the end gives the medians over rounds.

  pip install onnxruntime onnx numpy
  python3 benches/ort_conv3d.py [--rounds 3] [--iters 15] [--no-ours]
"""
import argparse
import os
import re
import statistics
import subprocess
import time

import numpy as np
import onnx
import onnxruntime as ort
from onnx import TensorProto, helper, numpy_helper

RNG = np.random.default_rng(0)


def weight(name, shape, scale=0.1):
    return numpy_helper.from_array((RNG.standard_normal(shape) * scale).astype(np.float32), name)


class Graph:
    """Collects nodes and initialisers; counts conv FLOPs (2 per multiply-add)."""

    def __init__(self):
        self.nodes, self.inits, self.flops, self.n = [], [], 0, 0

    def name(self, p):
        self.n += 1
        return f"{p}{self.n}"

    def conv(self, x, c_in, c_out, dims, stride=1, bias=False):
        w = self.name("w")
        self.inits.append(weight(w, (c_out, c_in, 3, 3, 3)))
        inputs = [x, w]
        if bias:
            b = self.name("b")
            self.inits.append(weight(b, (c_out,)))
            inputs.append(b)
        y = self.name("conv")
        self.nodes.append(helper.make_node("Conv", inputs, [y], kernel_shape=[3, 3, 3],
                                           pads=[1] * 6, strides=[stride] * 3))
        out = [(d + 2 - 3) // stride + 1 for d in dims]
        self.flops += 2 * c_out * c_in * 27 * int(np.prod(out))
        return y, out

    def deconv(self, x, c_in, c_out, dims):
        w = self.name("w")
        self.inits.append(weight(w, (c_in, c_out, 3, 3, 3)))
        y = self.name("deconv")
        self.nodes.append(helper.make_node("ConvTranspose", [x, w], [y], kernel_shape=[3, 3, 3],
                                           pads=[1] * 6, strides=[2] * 3, output_padding=[1] * 3))
        self.flops += 2 * c_out * c_in * 27 * int(np.prod(dims))
        return y, [2 * d for d in dims]

    def bn_relu(self, x, c):
        names = [self.name(p) for p in ("g", "beta", "mean", "var")]
        vals = [np.ones(c), np.zeros(c), RNG.standard_normal(c) * 0.1, np.ones(c) + RNG.random(c)]
        for n, v in zip(names, vals):
            self.inits.append(numpy_helper.from_array(v.astype(np.float32), n))
        y, r = self.name("bn"), self.name("relu")
        self.nodes.append(helper.make_node("BatchNormalization", [x] + names, [y], epsilon=1e-5))
        self.nodes.append(helper.make_node("Relu", [y], [r]))
        return r

    def cbr(self, x, c_in, c_out, dims, stride=1):
        y, out = self.conv(x, c_in, c_out, dims, stride)
        return self.bn_relu(y, c_out), out

    def add(self, a, b):
        y = self.name("add")
        self.nodes.append(helper.make_node("Add", [a, b], [y]))
        return y


def conv_layer_model():
    g = Graph()
    g.conv("x", 8, 8, [128, 16, 128])
    g.nodes[-1].output[0] = "y"
    inp = helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 8, 128, 16, 128])
    out = helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 8, 128, 16, 128])
    return g, helper.make_graph(g.nodes, "conv3d", [inp], [out], g.inits)


def unet_model():
    """MVSNet CostRegNet: conv0 (1->8), strided 8->16->32->64 with a same-size conv after each,
    three transposed-conv upsamplings with skip additions, prob conv 8->1, softmax over range
    (axis 2 of [N, 1, R, E, A]), soft-argmax with the bin ranges."""
    g = Graph()
    dims = [128, 16, 128]
    c0, d0 = g.cbr("x", 1, 8, dims)
    c1, d1 = g.cbr(c0, 8, 16, d0, stride=2)
    c2, _ = g.cbr(c1, 16, 16, d1)
    c3, d3 = g.cbr(c2, 16, 32, d1, stride=2)
    c4, _ = g.cbr(c3, 32, 32, d3)
    c5, d5 = g.cbr(c4, 32, 64, d3, stride=2)
    c6, _ = g.cbr(c5, 64, 64, d5)
    u7, _ = g.deconv(c6, 64, 32, d5)
    x = g.add(c4, g.bn_relu(u7, 32))
    u9, _ = g.deconv(x, 32, 16, d3)
    x = g.add(c2, g.bn_relu(u9, 16))
    u11, _ = g.deconv(x, 16, 8, d1)
    x = g.add(c0, g.bn_relu(u11, 8))
    logits, _ = g.conv(x, 8, 1, d0, bias=True)
    ranges = numpy_helper.from_array(
        (np.arange(128, dtype=np.float32) * 0.059).reshape(1, 1, 128, 1, 1), "ranges")
    g.inits.append(ranges)
    g.nodes.append(helper.make_node("Softmax", [logits], ["prob"], axis=2))
    g.nodes.append(helper.make_node("Mul", ["prob", "ranges"], ["weighted"]))
    axes = numpy_helper.from_array(np.array([2], dtype=np.int64), "axes")
    g.inits.append(axes)
    g.nodes.append(helper.make_node("ReduceSum", ["weighted", "axes"], ["depth"], keepdims=0))
    inp = helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 1, 128, 16, 128])
    outs = [helper.make_tensor_value_info("prob", TensorProto.FLOAT, [1, 1, 128, 16, 128]),
            helper.make_tensor_value_info("depth", TensorProto.FLOAT, [1, 1, 16, 128])]
    return g, helper.make_graph(g.nodes, "costregnet", [inp], outs, g.inits)


def session(graph, threads):
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    onnx.checker.check_model(model)
    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    return ort.InferenceSession(model.SerializeToString(), so, providers=["CPUExecutionProvider"])


def median_ms(fn, iters):
    fn()
    times = []
    for _ in range(iters):
        t = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t) * 1e3)
    return statistics.median(times)


def run_ours(iters, threads, fallbacks):
    """Our bench binaries; with `fallbacks` also the layer on the AVX2 and vol2col + gemm kernels."""
    results = {}
    runs = [(None, ["--bench", "conv3d", "--bench", "unet"])]
    runs += [(cap, ["--bench", "conv3d"]) for cap in fallbacks]
    for cap, benches in runs:
        env = dict(os.environ, RAYON_NUM_THREADS=str(threads))
        env.pop("RADARFLOW_NN3D_KERNELS", None)
        if cap:
            env["RADARFLOW_NN3D_KERNELS"] = cap
        cmd = ["cargo", "bench", "-q", "-p", "radarflow-nn3d"] + benches + ["--", "--iters", str(iters)]
        out = subprocess.run(cmd, check=True, capture_output=True, text=True, env=env).stdout
        results.update({m[1]: float(m[2]) for m in re.finditer(r"^RESULT (\S+) ([0-9.]+)", out, re.M)})
    return results


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--iters", type=int, default=15)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--no-ours", action="store_true", help="time ONNX Runtime only")
    ap.add_argument("--fallbacks", action="store_true",
                    help="also time our layer on the AVX2 and the vol2col + gemm kernels")
    a = ap.parse_args()

    gl, layer = conv_layer_model()
    gu, unet = unet_model()
    s_layer, s_unet = session(layer, a.threads), session(unet, a.threads)
    x_layer = RNG.standard_normal((1, 8, 128, 16, 128)).astype(np.float32)
    x_unet = RNG.standard_normal((1, 1, 128, 16, 128)).astype(np.float32)
    print(f"# onnxruntime {ort.__version__}, {a.threads} intra-op threads; layer "
          f"{gl.flops / 1e9:.3f} GFLOP, U-Net {gu.flops / 1e9:.3f} GFLOP (convs)")
    results = {}
    for r in range(a.rounds):
        results.setdefault("ort_conv3d_forward", []).append(
            median_ms(lambda: s_layer.run(None, {"x": x_layer}), a.iters))
        results.setdefault("ort_unet_inference", []).append(
            median_ms(lambda: s_unet.run(None, {"x": x_unet}), a.iters))
        if not a.no_ours:
            for k, v in run_ours(a.iters, a.threads, ["avx2", "gemm"] if a.fallbacks else []).items():
                results.setdefault(k, []).append(v)
        print(f"# round {r + 1}: " + ", ".join(f"{k} {v[-1]:.2f} ms" for k, v in results.items()),
              flush=True)
    flops = {"ort_conv3d_forward": gl.flops, "nn3d_conv3d_forward": gl.flops,
             "nn3d_conv3d_forward_avx2": gl.flops, "nn3d_conv3d_forward_gemm": gl.flops,
             "nn3d_conv3d_backward_avx2": 2 * gl.flops, "nn3d_conv3d_backward_gemm": 2 * gl.flops,
             "candle_conv2d_equivalent": gl.flops, "nn3d_conv3d_backward": 2 * gl.flops,
             "ort_unet_inference": gu.flops, "nn3d_unet_inference": gu.flops,
             "nn3d_unet_train_step": 3 * gu.flops}
    print(f"threads {a.threads}, {a.rounds} rounds of {a.iters} iterations")
    print("| case | median ms over rounds (min..max) | GFLOP/s |")
    print("|---|---|---|")
    for k, v in results.items():
        m = statistics.median(v)
        gf = f"{flops[k] / m / 1e6:.1f}" if k in flops else "-"
        print(f"| {k} | {m:.2f} ({min(v):.2f}..{max(v):.2f}) | {gf} |")


if __name__ == "__main__":
    main()
