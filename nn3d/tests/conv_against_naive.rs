//! conv3d and conv_transpose3d, forward and backward (input and weight gradients), against plain
//! loop references on random shapes with per-axis stride, padding and dilation.

// The references index several per-axis arrays by the same axis: index loops read clearest.
#![allow(clippy::needless_range_loop)]

use candle_core::{Device, Tensor, Var};
use radarflow_nn3d::{Conv3dConfig, ConvTranspose3dConfig, conv_transpose3d, conv3d};

/// A small deterministic generator (xorshift64*) for test data.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
    fn uniform(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
    }
    fn vec(&mut self, n: usize) -> Vec<f32> {
        (0..n).map(|_| self.uniform()).collect()
    }
}

/// Sizes of one forward convolution, `in_*` = the input of the convolution.
#[derive(Debug, Clone, Copy)]
struct Case {
    n: usize,
    c_in: usize,
    c_out: usize,
    in_dims: [usize; 3],
    kernel: [usize; 3],
    stride: [usize; 3],
    padding: [usize; 3],
    dilation: [usize; 3],
}

impl Case {
    fn out_dims(&self) -> [usize; 3] {
        let mut o = [0; 3];
        for a in 0..3 {
            let extent = self.dilation[a] * (self.kernel[a] - 1) + 1;
            o[a] = (self.in_dims[a] + 2 * self.padding[a] - extent) / self.stride[a] + 1;
        }
        o
    }

    fn random(rng: &mut Rng) -> Self {
        loop {
            let mut c = Case {
                n: 1 + rng.below(2),
                c_in: 1 + rng.below(4),
                c_out: 1 + rng.below(4),
                in_dims: [0; 3],
                kernel: [0; 3],
                stride: [0; 3],
                padding: [0; 3],
                dilation: [0; 3],
            };
            for a in 0..3 {
                c.in_dims[a] = 1 + rng.below(7);
                c.kernel[a] = 1 + rng.below(3);
                c.stride[a] = 1 + rng.below(3);
                c.padding[a] = rng.below(3);
                c.dilation[a] = 1 + rng.below(2);
            }
            let fits =
                (0..3).all(|a| c.dilation[a] * (c.kernel[a] - 1) < c.in_dims[a] + 2 * c.padding[a]);
            if fits {
                return c;
            }
        }
    }

    /// Calls `f(x_index, w_index, y_index)` for every multiply-add of the forward convolution.
    fn for_each_tap(&self, mut f: impl FnMut(usize, usize, usize)) {
        let [id, ih, iw] = self.in_dims;
        let [od, oh, ow] = self.out_dims();
        let [kd, kh, kw] = self.kernel;
        for n in 0..self.n {
            for co in 0..self.c_out {
                for z in 0..od {
                    for y in 0..oh {
                        for x in 0..ow {
                            let yi = (((n * self.c_out + co) * od + z) * oh + y) * ow + x;
                            for ci in 0..self.c_in {
                                for a in 0..kd {
                                    for b in 0..kh {
                                        for c in 0..kw {
                                            let pz = (z * self.stride[0] + a * self.dilation[0])
                                                as isize
                                                - self.padding[0] as isize;
                                            let py = (y * self.stride[1] + b * self.dilation[1])
                                                as isize
                                                - self.padding[1] as isize;
                                            let px = (x * self.stride[2] + c * self.dilation[2])
                                                as isize
                                                - self.padding[2] as isize;
                                            if pz < 0
                                                || py < 0
                                                || px < 0
                                                || pz as usize >= id
                                                || py as usize >= ih
                                                || px as usize >= iw
                                            {
                                                continue;
                                            }
                                            let xi = (((n * self.c_in + ci) * id + pz as usize)
                                                * ih
                                                + py as usize)
                                                * iw
                                                + px as usize;
                                            let wi = (((co * self.c_in + ci) * kd + a) * kh + b)
                                                * kw
                                                + c;
                                            f(xi, wi, yi);
                                        }
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
    }

    fn x_len(&self) -> usize {
        self.n * self.c_in * self.in_dims.iter().product::<usize>()
    }
    fn y_len(&self) -> usize {
        self.n * self.c_out * self.out_dims().iter().product::<usize>()
    }
    fn w_len(&self) -> usize {
        self.c_out * self.c_in * self.kernel.iter().product::<usize>()
    }
    fn x_shape(&self) -> Vec<usize> {
        let [d, h, w] = self.in_dims;
        vec![self.n, self.c_in, d, h, w]
    }
    fn y_shape(&self) -> Vec<usize> {
        let [d, h, w] = self.out_dims();
        vec![self.n, self.c_out, d, h, w]
    }
    fn w_shape(&self) -> Vec<usize> {
        let [d, h, w] = self.kernel;
        vec![self.c_out, self.c_in, d, h, w]
    }
}

fn flat(t: &Tensor) -> Vec<f32> {
    t.flatten_all().unwrap().to_vec1::<f32>().unwrap()
}

fn assert_close(what: &str, case: &Case, got: &[f32], want: &[f32]) {
    assert_eq!(got.len(), want.len(), "{what}: length, {case:?}");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= 1e-4 * (1.0 + w.abs()),
            "{what}[{i}]: {g} vs reference {w}, {case:?}"
        );
    }
}

#[test]
fn conv3d_forward_and_gradients_match_loops() {
    let mut rng = Rng(0x5eed_1234_abcd_0001);
    for _ in 0..40 {
        let case = Case::random(&mut rng);
        let (xv, wv, rv) = (
            rng.vec(case.x_len()),
            rng.vec(case.w_len()),
            rng.vec(case.y_len()),
        );
        let (mut y, mut dx, mut dw) = (
            vec![0.0f32; case.y_len()],
            vec![0.0f32; case.x_len()],
            vec![0.0f32; case.w_len()],
        );
        case.for_each_tap(|xi, wi, yi| {
            y[yi] += xv[xi] * wv[wi];
            dx[xi] += rv[yi] * wv[wi];
            dw[wi] += rv[yi] * xv[xi];
        });
        let dev = Device::Cpu;
        let x = Var::from_vec(xv, case.x_shape(), &dev).unwrap();
        let w = Var::from_vec(wv, case.w_shape(), &dev).unwrap();
        let r = Tensor::from_vec(rv, case.y_shape(), &dev).unwrap();
        let cfg = Conv3dConfig {
            stride: case.stride,
            padding: case.padding,
            dilation: case.dilation,
        };
        let out = conv3d(x.as_tensor(), w.as_tensor(), &cfg).unwrap();
        assert_eq!(out.dims(), case.y_shape().as_slice(), "{case:?}");
        assert_close("y", &case, &flat(&out), &y);
        let grads = (out * &r).unwrap().sum_all().unwrap().backward().unwrap();
        assert_close("dx", &case, &flat(grads.get(&x).unwrap()), &dx);
        assert_close("dw", &case, &flat(grads.get(&w).unwrap()), &dw);
    }
}

#[test]
fn conv_transpose3d_forward_and_gradients_match_loops() {
    let mut rng = Rng(0x5eed_1234_abcd_0002);
    let mut checked = 0;
    for _ in 0..60 {
        // The transposed convolution maps the forward convolution's output back to its input: its
        // input is `y`-shaped, its output `x`-shaped, its weight [C_out_fwd, C_in_fwd, k] = [C_in_t, C_out_t, k].
        let case = Case::random(&mut rng);
        // Output padding picks among input lengths the forward convolution maps to the same size.
        let mut output_padding = [0; 3];
        for a in 0..3 {
            let extent = case.dilation[a] * (case.kernel[a] - 1) + 1;
            output_padding[a] = (case.in_dims[a] + 2 * case.padding[a] - extent) % case.stride[a];
            if output_padding[a] >= case.dilation[a].max(case.stride[a]) {
                output_padding[a] = 0;
            }
        }
        let mut t_out_dims = [0; 3];
        let od = case.out_dims();
        for a in 0..3 {
            let full = (od[a] - 1) * case.stride[a]
                + case.dilation[a] * (case.kernel[a] - 1)
                + output_padding[a]
                + 1;
            t_out_dims[a] = full - 2 * case.padding[a];
        }
        if t_out_dims != case.in_dims {
            // Padding larger than the kernel reach: the transpose trims more than the forward pads.
            continue;
        }
        let (tv, wv, rv) = (
            rng.vec(case.y_len()),
            rng.vec(case.w_len()),
            rng.vec(case.x_len()),
        );
        let (mut out_ref, mut dt, mut dw) = (
            vec![0.0f32; case.x_len()],
            vec![0.0f32; case.y_len()],
            vec![0.0f32; case.w_len()],
        );
        case.for_each_tap(|xi, wi, yi| {
            out_ref[xi] += tv[yi] * wv[wi];
            dt[yi] += rv[xi] * wv[wi];
            dw[wi] += rv[xi] * tv[yi];
        });
        let dev = Device::Cpu;
        let t = Var::from_vec(tv, case.y_shape(), &dev).unwrap();
        let w = Var::from_vec(wv, case.w_shape(), &dev).unwrap();
        let r = Tensor::from_vec(rv, case.x_shape(), &dev).unwrap();
        let cfg = ConvTranspose3dConfig {
            stride: case.stride,
            padding: case.padding,
            output_padding,
            dilation: case.dilation,
        };
        let out = conv_transpose3d(t.as_tensor(), w.as_tensor(), &cfg).unwrap();
        assert_eq!(out.dims(), case.x_shape().as_slice(), "{case:?}");
        assert_close("out", &case, &flat(&out), &out_ref);
        let grads = (out * &r).unwrap().sum_all().unwrap().backward().unwrap();
        assert_close("d input", &case, &flat(grads.get(&t).unwrap()), &dt);
        assert_close("dw", &case, &flat(grads.get(&w).unwrap()), &dw);
        checked += 1;
    }
    assert!(
        checked >= 20,
        "only {checked} random cases were representable"
    );
}

#[test]
fn conv3d_accepts_non_contiguous_input() {
    let mut rng = Rng(7);
    let dev = Device::Cpu;
    let x = Tensor::from_vec(rng.vec(2 * 3 * 4 * 5 * 6), (2, 3, 4, 6, 5), &dev).unwrap();
    let xt = x.transpose(3, 4).unwrap();
    let w = Tensor::from_vec(rng.vec(2 * 3 * 8), (2, 3, 2, 2, 2), &dev).unwrap();
    let cfg = Conv3dConfig::default();
    let a = conv3d(&xt, &w, &cfg).unwrap();
    let b = conv3d(&xt.contiguous().unwrap(), &w, &cfg).unwrap();
    assert_eq!(flat(&a), flat(&b));
}

#[test]
fn conv3d_reports_bad_operands() {
    let dev = Device::Cpu;
    let x = Tensor::zeros((1, 2, 3, 3, 3), candle_core::DType::F32, &dev).unwrap();
    let w = Tensor::zeros((1, 3, 1, 1, 1), candle_core::DType::F32, &dev).unwrap();
    assert!(conv3d(&x, &w, &Conv3dConfig::default()).is_err());
    let w64 = Tensor::zeros((1, 2, 1, 1, 1), candle_core::DType::F64, &dev).unwrap();
    assert!(conv3d(&x, &w64, &Conv3dConfig::default()).is_err());
}

#[test]
fn empty_batches_and_channel_counts_give_empty_outputs() {
    let dev = Device::Cpu;
    let cfg = Conv3dConfig {
        padding: [1; 3],
        ..Default::default()
    };
    for (x_dims, w_dims, out_dims) in [
        ((0, 2, 3, 3, 3), (4, 2, 3, 3, 3), vec![0, 4, 3, 3, 3]),
        ((1, 2, 3, 3, 3), (0, 2, 3, 3, 3), vec![1, 0, 3, 3, 3]),
        ((1, 0, 3, 3, 3), (4, 0, 3, 3, 3), vec![1, 4, 3, 3, 3]),
    ] {
        let x = Tensor::zeros(x_dims, candle_core::DType::F32, &dev).unwrap();
        let w = Tensor::zeros(w_dims, candle_core::DType::F32, &dev).unwrap();
        let y = conv3d(&x, &w, &cfg).unwrap();
        assert_eq!(y.dims(), out_dims.as_slice());
        let t = conv_transpose3d(
            &y,
            &w,
            &ConvTranspose3dConfig {
                padding: [1; 3],
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(t.dims(), x.dims());
    }
}
