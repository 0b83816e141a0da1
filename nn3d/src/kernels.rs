//! Chooses the CPU kernel for each convolution pass: the direct AVX-512 kernel where it applies,
//! tiled vol2col + gemm otherwise.

use crate::direct_avx2;
use crate::direct_avx512;
use crate::direct_avx512_transpose;
use crate::direct_avx512_weight_grad;
use crate::epilogue::Epilogue;
use crate::geometry::ConvGeometry;
use crate::im2col_gemm;

/// Which implementation computes a pass; exposed so benchmarks and tests can name it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KernelChoice {
    /// Direct convolution, AVX-512 microkernel.
    DirectAvx512,
    /// Direct convolution, AVX2 + FMA microkernel (CPUs without AVX-512).
    DirectAvx2,
    /// Direct transposed convolution (input gradient), AVX-512 microkernel.
    DirectTransposeAvx512,
    /// Tiled vol2col + gemm.
    Im2colGemm,
}

/// Name of the environment variable that caps the kernel families used: `gemm` (vol2col + gemm
/// only), `avx2` (no AVX-512 kernels) or `avx512` (no cap). For benchmarks of the fallbacks and
/// for ruling a kernel out when debugging; unset or any other value means no cap.
pub const KERNEL_CAP_ENV: &str = "RADARFLOW_NN3D_KERNELS";

/// Whether the cap in [`KERNEL_CAP_ENV`] allows kernels of `family` (`"avx512"` or `"avx2"`).
fn allowed(family: &str) -> bool {
    match std::env::var(KERNEL_CAP_ENV).as_deref() {
        Ok("gemm") => false,
        Ok("avx2") => family == "avx2",
        _ => true,
    }
}

/// The forward kernel used for `g`.
pub fn forward_kernel(g: &ConvGeometry) -> KernelChoice {
    if allowed("avx512") && direct_avx512::applies(g) {
        KernelChoice::DirectAvx512
    } else if allowed("avx2") && direct_avx2::applies(g) {
        KernelChoice::DirectAvx2
    } else {
        KernelChoice::Im2colGemm
    }
}

/// The input gradient of a stride-1 convolution is the forward convolution of the output gradient
/// with the spatially flipped, channel-swapped kernel and padding `dilation * (k - 1) - padding`.
/// Returns that convolution's geometry where the padding is non-negative.
fn flipped_geometry(g: &ConvGeometry) -> Option<ConvGeometry> {
    if g.stride != [1; 3] {
        return None;
    }
    let mut padding = [0; 3];
    for (a, p) in padding.iter_mut().enumerate() {
        *p = (g.dilation[a] * (g.kernel[a] - 1)).checked_sub(g.padding[a])?;
    }
    Some(ConvGeometry {
        batch: g.batch,
        in_channels: g.out_channels,
        out_channels: g.in_channels,
        in_dims: g.out_dims,
        out_dims: g.in_dims,
        kernel: g.kernel,
        stride: [1; 3],
        padding,
        dilation: g.dilation,
    })
}

/// The input-gradient kernel used for `g` (also the transposed convolution's forward).
pub fn backward_input_kernel(g: &ConvGeometry) -> KernelChoice {
    match flipped_geometry(g) {
        Some(f) if allowed("avx512") && direct_avx512::applies(&f) => KernelChoice::DirectAvx512,
        _ if allowed("avx512") && direct_avx512_transpose::applies(g) => {
            KernelChoice::DirectTransposeAvx512
        }
        Some(f) if allowed("avx2") && direct_avx2::applies(&f) => KernelChoice::DirectAvx2,
        _ => KernelChoice::Im2colGemm,
    }
}

/// `w [C_out, C_in, k]` -> `w' [C_in, C_out, k]` flipped along the three spatial axes.
fn flip_weights(g: &ConvGeometry, w: &[f32]) -> Vec<f32> {
    let [kd_n, kh_n, kw_n] = g.kernel;
    let k = g.kernel_volume();
    let mut out = vec![0.0f32; w.len()];
    for co in 0..g.out_channels {
        for ci in 0..g.in_channels {
            for kd in 0..kd_n {
                for kh in 0..kh_n {
                    for kw in 0..kw_n {
                        let src = (co * g.in_channels + ci) * k + (kd * kh_n + kh) * kw_n + kw;
                        let dst = (ci * g.out_channels + co) * k
                            + ((kd_n - 1 - kd) * kh_n + (kh_n - 1 - kh)) * kw_n
                            + (kw_n - 1 - kw);
                        out[dst] = w[src];
                    }
                }
            }
        }
    }
    out
}

/// `y = conv3d(x, w)`, then `ep` per output channel (fused into the stores where the kernel can).
pub(crate) fn forward(g: &ConvGeometry, x: &[f32], w: &[f32], ep: Option<Epilogue>) -> Vec<f32> {
    let unfused = |mut y: Vec<f32>| {
        if let Some(e) = ep {
            e.apply(&mut y, g.out_channels, g.out_volume());
        }
        y
    };
    match forward_kernel(g) {
        KernelChoice::DirectAvx512 => direct_avx512::forward(g, x, w, ep),
        KernelChoice::DirectAvx2 => unfused(direct_avx2::forward(g, x, w)),
        _ => unfused(im2col_gemm::forward(g, x, w)),
    }
}

/// `dx` from `dy` and `w` (a transposed convolution's output), then `ep` per `dx` channel.
pub(crate) fn backward_input(
    g: &ConvGeometry,
    dy: &[f32],
    w: &[f32],
    ep: Option<Epilogue>,
) -> Vec<f32> {
    let unfused = |mut dx: Vec<f32>| {
        if let Some(e) = ep {
            e.apply(&mut dx, g.in_channels, g.in_volume());
        }
        dx
    };
    match (backward_input_kernel(g), flipped_geometry(g)) {
        (KernelChoice::DirectAvx512, Some(f)) => {
            direct_avx512::forward(&f, dy, &flip_weights(g, w), ep)
        }
        (KernelChoice::DirectAvx2, Some(f)) => {
            unfused(direct_avx2::forward(&f, dy, &flip_weights(g, w)))
        }
        (KernelChoice::DirectTransposeAvx512, _) => {
            direct_avx512_transpose::backward_input(g, dy, w, ep)
        }
        _ => unfused(im2col_gemm::backward_input(g, dy, w)),
    }
}

/// `dw` from `x` and `dy`.
pub(crate) fn backward_weight(g: &ConvGeometry, x: &[f32], dy: &[f32]) -> Vec<f32> {
    match backward_weight_kernel(g) {
        KernelChoice::DirectAvx512 => direct_avx512_weight_grad::backward_weight(g, x, dy),
        _ => im2col_gemm::backward_weight(g, x, dy),
    }
}

/// The weight-gradient kernel used for `g`.
pub fn backward_weight_kernel(g: &ConvGeometry) -> KernelChoice {
    if allowed("avx512") && direct_avx512_weight_grad::applies(g) {
        KernelChoice::DirectAvx512
    } else {
        KernelChoice::Im2colGemm
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Conv3dConfig;

    fn data(n: usize, seed: u32) -> Vec<f32> {
        (0..n)
            .map(|i| {
                ((i as u32).wrapping_mul(2_654_435_761).wrapping_add(seed) % 1000) as f32 / 500.0
                    - 1.0
            })
            .collect()
    }

    fn max_diff(a: &[f32], b: &[f32]) -> f32 {
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f32::max)
    }

    /// Shapes that reach every path of the direct kernel: two output-channel blocks (one partial),
    /// rows of 3-, 2- and 1-vector chunks with a ragged end, padding and dilation along W.
    const CASES: [([usize; 5], [usize; 5], Conv3dConfig); 7] = [
        (
            [1, 3, 4, 3, 200],
            [1, 3, 3, 3, 3],
            Conv3dConfig {
                stride: [1, 1, 1],
                padding: [1, 1, 1],
                dilation: [1, 1, 1],
            },
        ),
        (
            [1, 2, 3, 3, 90],
            [3, 2, 1, 3, 3],
            Conv3dConfig {
                stride: [1, 1, 1],
                padding: [0, 1, 1],
                dilation: [1, 1, 1],
            },
        ),
        (
            [1, 4, 7, 6, 41],
            [9, 4, 3, 3, 3],
            Conv3dConfig {
                stride: [2, 2, 2],
                padding: [1, 1, 1],
                dilation: [1, 1, 1],
            },
        ),
        (
            [2, 3, 5, 4, 50],
            [6, 3, 2, 2, 4],
            Conv3dConfig {
                stride: [1, 2, 3],
                padding: [1, 0, 2],
                dilation: [1, 1, 2],
            },
        ),
        (
            [1, 3, 5, 6, 70],
            [11, 3, 3, 3, 3],
            Conv3dConfig {
                stride: [2, 1, 1],
                padding: [1, 2, 1],
                dilation: [1, 1, 2],
            },
        ),
        (
            [2, 9, 4, 3, 33],
            [8, 9, 2, 3, 1],
            Conv3dConfig {
                stride: [1, 2, 1],
                padding: [0, 1, 0],
                dilation: [2, 1, 1],
            },
        ),
        (
            [1, 2, 3, 3, 17],
            [5, 2, 1, 1, 5],
            Conv3dConfig {
                stride: [1, 1, 1],
                padding: [0, 0, 3],
                dilation: [1, 1, 1],
            },
        ),
    ];

    #[test]
    fn direct_kernel_matches_im2col_gemm() {
        for (x_dims, w_dims, cfg) in CASES {
            let g = ConvGeometry::for_conv(&x_dims, &w_dims, &cfg).unwrap();
            if forward_kernel(&g) != KernelChoice::DirectAvx512 {
                // No AVX-512 on this CPU: only the gemm path exists here.
                continue;
            }
            let x = data(x_dims.iter().product(), 1);
            let w = data(w_dims.iter().product(), 2);
            let d = max_diff(
                &direct_avx512::forward(&g, &x, &w, None),
                &im2col_gemm::forward(&g, &x, &w),
            );
            assert!(d < 1e-4, "forward {x_dims:?} {w_dims:?}: max diff {d}");
        }
    }

    #[test]
    fn flipped_input_gradient_matches_im2col_gemm() {
        for (x_dims, w_dims, mut cfg) in CASES {
            cfg.stride = [1; 3];
            let g = ConvGeometry::for_conv(&x_dims, &w_dims, &cfg).unwrap();
            let dy = data(g.output_shape().iter().product(), 3);
            let w = data(w_dims.iter().product(), 4);
            let d = max_diff(
                &backward_input(&g, &dy, &w, None),
                &im2col_gemm::backward_input(&g, &dy, &w),
            );
            assert!(
                d < 1e-4,
                "backward input {x_dims:?} {w_dims:?}: max diff {d}"
            );
        }
    }

    #[test]
    fn direct_transpose_kernel_matches_im2col_gemm() {
        let cases: [([usize; 5], [usize; 5], Conv3dConfig); 4] = [
            (
                [1, 11, 9, 6, 37],
                [5, 11, 3, 3, 3],
                Conv3dConfig {
                    stride: [2, 2, 2],
                    padding: [1, 1, 1],
                    dilation: [1, 1, 1],
                },
            ),
            (
                [2, 3, 7, 5, 70],
                [9, 3, 3, 2, 3],
                Conv3dConfig {
                    stride: [2, 1, 2],
                    padding: [0, 1, 2],
                    dilation: [1, 2, 2],
                },
            ),
            (
                [1, 4, 6, 4, 16],
                [3, 4, 2, 3, 1],
                Conv3dConfig {
                    stride: [3, 2, 1],
                    padding: [1, 0, 0],
                    dilation: [1, 1, 1],
                },
            ),
            (
                [1, 2, 4, 4, 33],
                [2, 2, 1, 1, 4],
                Conv3dConfig {
                    stride: [1, 1, 2],
                    padding: [0, 0, 3],
                    dilation: [1, 1, 1],
                },
            ),
        ];
        for (x_dims, w_dims, cfg) in cases {
            let g = ConvGeometry::for_conv(&x_dims, &w_dims, &cfg).unwrap();
            if backward_input_kernel(&g) != KernelChoice::DirectTransposeAvx512 {
                continue;
            }
            let dy = data(g.output_shape().iter().product(), 5);
            let w = data(w_dims.iter().product(), 6);
            let d = max_diff(
                &direct_avx512_transpose::backward_input(&g, &dy, &w, None),
                &im2col_gemm::backward_input(&g, &dy, &w),
            );
            assert!(
                d < 1e-4,
                "transpose {x_dims:?} {w_dims:?} {cfg:?}: max diff {d}"
            );
        }
    }

    #[test]
    fn direct_weight_gradient_matches_im2col_gemm() {
        for (x_dims, w_dims, cfg) in CASES {
            let g = ConvGeometry::for_conv(&x_dims, &w_dims, &cfg).unwrap();
            if backward_weight_kernel(&g) != KernelChoice::DirectAvx512 {
                continue;
            }
            let x = data(x_dims.iter().product(), 7);
            let dy = data(g.output_shape().iter().product(), 8);
            let direct = direct_avx512_weight_grad::backward_weight(&g, &x, &dy);
            let gemm = im2col_gemm::backward_weight(&g, &x, &dy);
            let scale = gemm.iter().fold(1.0f32, |m, v| m.max(v.abs()));
            let d = max_diff(&direct, &gemm);
            assert!(
                d < 1e-5 * scale.max(1.0) * 10.0,
                "weight grad {x_dims:?} {w_dims:?}: max diff {d}"
            );
        }
    }

    #[test]
    fn avx2_kernel_matches_im2col_gemm() {
        for (x_dims, w_dims, cfg) in CASES {
            let g = ConvGeometry::for_conv(&x_dims, &w_dims, &cfg).unwrap();
            if !direct_avx2::applies(&g) {
                continue;
            }
            let x = data(x_dims.iter().product(), 9);
            let w = data(w_dims.iter().product(), 10);
            let d = max_diff(
                &direct_avx2::forward(&g, &x, &w),
                &im2col_gemm::forward(&g, &x, &w),
            );
            assert!(d < 1e-4, "avx2 forward {x_dims:?} {w_dims:?}: max diff {d}");
        }
    }
}
