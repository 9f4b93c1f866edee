//! The network of one ensemble member and its hand-written f32 forward pass (plain Rust, no
//! candle), batched over pedestrians. Training (feature `train`) runs the same equations in
//! candle; a test checks that both give the same outputs for the same weights.
//!
//! Architecture (hidden size `H`, default 64):
//! - encoder GRU over the 8 observed steps, input `[x, y, u, v]` (see `features`), states `E_t`;
//! - decoder GRU, initial state `E_8`, input at step `k` the previous predicted mean
//!   (canonical frame, divided by `pos_scale_m`; zero at the first step);
//! - Luong attention: `score_t = d_k . (W_a E_t)`, `alpha = softmax(score)`,
//!   `c_k = sum_t alpha_t E_t`;
//! - `a_k = tanh(W_c [d_k; c_k] + b_c)`, `o_k = W_o a_k + b_o` (5 outputs);
//! - mean (canonical frame, metres): the constant-velocity prior `(speed * dt * k, 0)` plus
//!   `pos_scale_m * (o_0, o_1)`;
//! - covariance `Sigma = L L^T`, `L = pos_scale_m * [[l11, 0], [l21, l22]]` with
//!   `l11 = softplus(o_2) + 0.01`, `l21 = o_3`, `l22 = softplus(o_4) + 0.01`: a Cholesky factor
//!   with a positive diagonal, so `Sigma` is positive definite for every finite output.
//!
//! GRU gates follow PyTorch / candle: `r = s(W_ir x + b_ir + W_hr h + b_hr)`,
//! `z = s(W_iz x + b_iz + W_hz h + b_hz)`, `n = tanh(W_in x + b_in + r (W_hn h + b_hn))`,
//! `h' = (1 - z) n + z h`, weights stacked `[r; z; n]`.

use crate::data::{OBS_LEN, PRED_LEN};

use super::features::IN_DIM;

/// Decoder input width.
pub const DEC_IN: usize = 2;
/// Outputs per step.
pub const OUT_DIM: usize = 5;
/// Default floor added to the softplus diagonal of the Cholesky factor (in units of
/// `pos_scale_m`); a model stores its own in `TrainConfig::min_diag`.
pub const MIN_DIAG: f32 = 0.01;

/// Tensor names and shapes for hidden size `h` (the safetensors layout).
pub fn param_shapes(h: usize) -> Vec<(&'static str, Vec<usize>)> {
    vec![
        ("enc.w_ih", vec![3 * h, IN_DIM]),
        ("enc.w_hh", vec![3 * h, h]),
        ("enc.b_ih", vec![3 * h]),
        ("enc.b_hh", vec![3 * h]),
        ("dec.w_ih", vec![3 * h, DEC_IN]),
        ("dec.w_hh", vec![3 * h, h]),
        ("dec.b_ih", vec![3 * h]),
        ("dec.b_hh", vec![3 * h]),
        ("att.w", vec![h, h]),
        ("comb.w", vec![h, 2 * h]),
        ("comb.b", vec![h]),
        ("out.w", vec![OUT_DIM, h]),
        ("out.b", vec![OUT_DIM]),
    ]
}

/// The weights of one member, row-major `(out, in)` as in the safetensors file.
#[derive(Debug, Clone, PartialEq)]
pub struct MemberWeights {
    pub hidden: usize,
    pub enc_w_ih: Vec<f32>,
    pub enc_w_hh: Vec<f32>,
    pub enc_b_ih: Vec<f32>,
    pub enc_b_hh: Vec<f32>,
    pub dec_w_ih: Vec<f32>,
    pub dec_w_hh: Vec<f32>,
    pub dec_b_ih: Vec<f32>,
    pub dec_b_hh: Vec<f32>,
    pub att_w: Vec<f32>,
    pub comb_w: Vec<f32>,
    pub comb_b: Vec<f32>,
    pub out_w: Vec<f32>,
    pub out_b: Vec<f32>,
}

impl MemberWeights {
    /// Build from named tensors (in [`param_shapes`] order), checking every shape.
    pub fn from_named(
        hidden: usize,
        mut get: impl FnMut(&str, &[usize]) -> Result<Vec<f32>, String>,
    ) -> Result<Self, String> {
        let shapes = param_shapes(hidden);
        let mut v: Vec<Vec<f32>> = Vec::with_capacity(shapes.len());
        for (name, shape) in &shapes {
            let data = get(name, shape)?;
            let n: usize = shape.iter().product();
            if data.len() != n {
                return Err(format!(
                    "tensor `{name}` has {} values, expected {n}",
                    data.len()
                ));
            }
            if data.iter().any(|x| !x.is_finite()) {
                return Err(format!("tensor `{name}` holds NaN or infinite values"));
            }
            v.push(data);
        }
        let mut it = v.into_iter();
        let mut next = || it.next().unwrap_or_default();
        Ok(MemberWeights {
            hidden,
            enc_w_ih: next(),
            enc_w_hh: next(),
            enc_b_ih: next(),
            enc_b_hh: next(),
            dec_w_ih: next(),
            dec_w_hh: next(),
            dec_b_ih: next(),
            dec_b_hh: next(),
            att_w: next(),
            comb_w: next(),
            comb_b: next(),
            out_w: next(),
            out_b: next(),
        })
    }

    /// Seeded initialisation (`ChaCha8Rng(seed)`): PyTorch's uniform `+-1/sqrt(fan_in)`,
    /// the output layer scaled by 0.1 so that a fresh member starts near the
    /// constant-velocity prior.
    pub fn random(hidden: usize, seed: u64) -> Self {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut get = |name: &str, shape: &[usize]| -> Result<Vec<f32>, String> {
            let n: usize = shape.iter().product();
            let fan_in = if shape.len() == 2 { shape[1] } else { hidden };
            let mut bound = 1.0 / (fan_in as f32).sqrt();
            if name.starts_with("out.") {
                bound *= 0.1;
            }
            Ok((0..n).map(|_| rng.random_range(-bound..bound)).collect())
        };
        // every shape is generated to match, so this cannot fail
        Self::from_named(hidden, &mut get).unwrap_or_else(|e| unreachable!("{e}"))
    }

    /// The tensors in [`param_shapes`] order.
    pub fn named(&self) -> Vec<(&'static str, Vec<usize>, &[f32])> {
        let data: [&[f32]; 13] = [
            &self.enc_w_ih,
            &self.enc_w_hh,
            &self.enc_b_ih,
            &self.enc_b_hh,
            &self.dec_w_ih,
            &self.dec_w_hh,
            &self.dec_b_ih,
            &self.dec_b_hh,
            &self.att_w,
            &self.comb_w,
            &self.comb_b,
            &self.out_w,
            &self.out_b,
        ];
        param_shapes(self.hidden)
            .into_iter()
            .zip(data)
            .map(|((n, s), d)| (n, s, d))
            .collect()
    }
}

/// Per-step output of one member for one pedestrian, canonical frame, metres.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepOut {
    pub mean: [f32; 2],
    /// Cholesky factor `[l11, l21, l22]` (metres).
    pub chol: [f32; 3],
}

/// Dot product with 32 independent accumulator lanes (vectorises to 4 AVX registers; the
/// summation order is fixed, so every instruction set gives the same bits).
#[inline(always)]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    const L: usize = 32;
    let mut acc = [0f32; L];
    let ca = a.chunks_exact(L);
    let cb = b.chunks_exact(L);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for l in 0..L {
            acc[l] += x[l] * y[l];
        }
    }
    let mut w = L;
    while w > 1 {
        w /= 2;
        for l in 0..w {
            acc[l] += acc[l + w];
        }
    }
    let mut s = acc[0];
    for (x, y) in ra.iter().zip(rb) {
        s += x * y;
    }
    s
}

/// Transpose a row-major `(rows, cols)` matrix.
pub fn transpose(w: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    let mut t = vec![0f32; w.len()];
    for r in 0..rows {
        for c in 0..cols {
            t[c * rows + r] = w[r * cols + c];
        }
    }
    t
}

/// Inference layout of one member: the weight matrices transposed (see [`matvec_t`]).
#[derive(Debug, Clone, PartialEq)]
pub struct FastWeights {
    pub hidden: usize,
    enc_wt_ih: Vec<f32>,
    enc_wt_hh: Vec<f32>,
    dec_wt_ih: Vec<f32>,
    dec_wt_hh: Vec<f32>,
    att_wt: Vec<f32>,
    comb_wt: Vec<f32>,
    /// Floor of the Cholesky diagonal, units of `pos_scale_m`.
    pub min_diag: f32,
    w: MemberWeights,
}

impl FastWeights {
    pub fn new(w: &MemberWeights) -> Self {
        Self::with_min_diag(w, MIN_DIAG)
    }

    pub fn with_min_diag(w: &MemberWeights, min_diag: f32) -> Self {
        let h = w.hidden;
        FastWeights {
            hidden: h,
            enc_wt_ih: transpose(&w.enc_w_ih, 3 * h, IN_DIM),
            enc_wt_hh: transpose(&w.enc_w_hh, 3 * h, h),
            dec_wt_ih: transpose(&w.dec_w_ih, 3 * h, DEC_IN),
            dec_wt_hh: transpose(&w.dec_w_hh, 3 * h, h),
            att_wt: transpose(&w.att_w, h, h),
            comb_wt: transpose(&w.comb_w, h, 2 * h),
            min_diag,
            w: w.clone(),
        }
    }
}

/// `exp(x)` for `x` in f32 range, relative error below 2e-7, written with basic arithmetic
/// only so that loops over it vectorise (`2^n * 2^f`, degree-6 polynomial for `2^f`).
#[inline(always)]
pub fn exp_approx(x: f32) -> f32 {
    let x = x.clamp(-87.0, 88.0);
    let t = x * std::f32::consts::LOG2_E;
    // round to nearest with the 1.5 * 2^23 trick (no SSE4.1 needed)
    let n = (t + 12_582_912.0) - 12_582_912.0;
    let f = (t - n) * std::f32::consts::LN_2; // |f| <= ln2 / 2
    let p = 1.0
        + f * (1.0
            + f * (0.5
                + f * (1.0 / 6.0 + f * (1.0 / 24.0 + f * (1.0 / 120.0 + f * (1.0 / 720.0))))));
    let bits = ((n as i32 + 127) as u32) << 23;
    p * f32::from_bits(bits)
}

#[inline(always)]
fn sigmoid_inplace(v: &mut [f32]) {
    for x in v {
        *x = 1.0 / (1.0 + exp_approx(-*x));
    }
}

#[inline(always)]
fn tanh_inplace(v: &mut [f32]) {
    for x in v {
        *x = 1.0 - 2.0 / (exp_approx(2.0 * *x) + 1.0);
    }
}

/// `log(1 + exp(x))`, stable.
#[inline]
pub fn softplus(x: f32) -> f32 {
    x.max(0.0) + (-x.abs()).exp().ln_1p()
}

struct Gru<'a> {
    w_ih: &'a [f32],
    w_hh: &'a [f32],
    b_ih: &'a [f32],
    b_hh: &'a [f32],
}

/// Forward pass of one member for a batch of pedestrians: `features[p]` are the network
/// inputs, `cv_step_m[p]` the constant-velocity displacement per step (`speed * dt`),
/// `pos_scale_m` the position scale. Returns `PRED_LEN` outputs per pedestrian.
pub fn forward(
    w: &MemberWeights,
    features: &[[f32; OBS_LEN * IN_DIM]],
    cv_step_m: &[f32],
    pos_scale_m: f32,
) -> Vec<[StepOut; PRED_LEN]> {
    forward_fast(&FastWeights::new(w), features, cv_step_m, pos_scale_m)
}

/// [`forward`] with pre-transposed weights (what the ensemble keeps after loading).
pub fn forward_fast(
    w: &FastWeights,
    features: &[[f32; OBS_LEN * IN_DIM]],
    cv_step_m: &[f32],
    pos_scale_m: f32,
) -> Vec<[StepOut; PRED_LEN]> {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU supports the features `forward_avx2` is compiled for (checked above).
        return unsafe { forward_avx2(w, features, cv_step_m, pos_scale_m) };
    }
    forward_generic::<false>(w, features, cv_step_m, pos_scale_m)
}

/// [`forward_generic`] compiled for AVX2 + FMA: the matrix products use fused multiply-adds,
/// so results differ from the portable path in the last bits (each path is deterministic).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn forward_avx2(
    w: &FastWeights,
    features: &[[f32; OBS_LEN * IN_DIM]],
    cv_step_m: &[f32],
    pos_scale_m: f32,
) -> Vec<[StepOut; PRED_LEN]> {
    forward_generic::<true>(w, features, cv_step_m, pos_scale_m)
}

/// Pedestrians processed in lockstep (register blocking of the matrix products).
const BLOCK: usize = 4;
/// Output width of one register block.
const LANES: usize = 16;

/// `y[p] = W x[p] + b` for the `BLOCK` inputs `x[p] = x[p * n..(p + 1) * n]`, `wt = W^T`
/// stored `(n, m)`. Each output starts at the bias and adds `x_i * w_i` in input order, so
/// the result does not depend on the block or vector width.
#[inline(always)]
fn matmul_t<const FMA: bool>(
    wt: &[f32],
    b: Option<&[f32]>,
    x: &[f32],
    n: usize,
    y: &mut [f32],
    m: usize,
) {
    let mut ob = 0;
    while ob + LANES <= m {
        let mut acc = [[0f32; LANES]; BLOCK];
        if let Some(b) = b {
            for a in acc.iter_mut() {
                a.copy_from_slice(&b[ob..ob + LANES]);
            }
        }
        for i in 0..n {
            let w = &wt[i * m + ob..i * m + ob + LANES];
            for (p, a) in acc.iter_mut().enumerate() {
                let xv = x[p * n + i];
                for l in 0..LANES {
                    a[l] = if FMA {
                        xv.mul_add(w[l], a[l])
                    } else {
                        a[l] + xv * w[l]
                    };
                }
            }
        }
        for (p, a) in acc.iter().enumerate() {
            y[p * m + ob..p * m + ob + LANES].copy_from_slice(a);
        }
        ob += LANES;
    }
    for o in ob..m {
        for p in 0..BLOCK {
            let mut v = b.map_or(0.0, |b| b[o]);
            for i in 0..n {
                v += x[p * n + i] * wt[i * m + o];
            }
            y[p * m + o] = v;
        }
    }
}

/// One GRU step for a block: `x` is `(BLOCK, n)`, `h` `(BLOCK, hd)`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn gru_block<const FMA: bool>(
    g: &Gru<'_>,
    x: &[f32],
    n: usize,
    h: &mut [f32],
    hd: usize,
    gi: &mut [f32],
    gh: &mut [f32],
) {
    matmul_t::<FMA>(g.w_ih, Some(g.b_ih), x, n, gi, 3 * hd);
    matmul_t::<FMA>(g.w_hh, Some(g.b_hh), h, hd, gh, 3 * hd);
    for p in 0..BLOCK {
        let gi = &mut gi[p * 3 * hd..(p + 1) * 3 * hd];
        let gh = &gh[p * 3 * hd..(p + 1) * 3 * hd];
        let h = &mut h[p * hd..(p + 1) * hd];
        for j in 0..2 * hd {
            gi[j] += gh[j];
        }
        sigmoid_inplace(&mut gi[..2 * hd]);
        let (rz, nn) = gi.split_at_mut(2 * hd);
        for j in 0..hd {
            nn[j] += rz[j] * gh[2 * hd + j];
        }
        tanh_inplace(nn);
        for j in 0..hd {
            let z = rz[hd + j];
            h[j] = (1.0 - z) * nn[j] + z * h[j];
        }
    }
}

#[inline(always)]
fn forward_generic<const FMA: bool>(
    f: &FastWeights,
    features: &[[f32; OBS_LEN * IN_DIM]],
    cv_step_m: &[f32],
    pos_scale_m: f32,
) -> Vec<[StepOut; PRED_LEN]> {
    let w = &f.w;
    let hd = w.hidden;
    let enc = Gru {
        w_ih: &f.enc_wt_ih,
        w_hh: &f.enc_wt_hh,
        b_ih: &w.enc_b_ih,
        b_hh: &w.enc_b_hh,
    };
    let dec = Gru {
        w_ih: &f.dec_wt_ih,
        w_hh: &f.dec_wt_hh,
        b_ih: &w.dec_b_ih,
        b_hh: &w.dec_b_hh,
    };
    let mut gi = vec![0f32; BLOCK * 3 * hd];
    let mut gh = vec![0f32; BLOCK * 3 * hd];
    // e[(p * OBS_LEN + t) * hd ..]: encoder state t of pedestrian p
    let mut e = vec![0f32; BLOCK * OBS_LEN * hd];
    let mut ew = vec![0f32; BLOCK * OBS_LEN * hd];
    let mut h = vec![0f32; BLOCK * hd];
    let mut x = vec![0f32; BLOCK * IN_DIM];
    let mut cat = vec![0f32; BLOCK * 2 * hd];
    let mut a = vec![0f32; BLOCK * hd];
    let mut o = [0f32; BLOCK * OUT_DIM];
    let mut prev = [0f32; BLOCK * DEC_IN];
    let mut out = Vec::with_capacity(features.len());
    for start in (0..features.len()).step_by(BLOCK) {
        let np = BLOCK.min(features.len() - start);
        // pad a short block by repeating its last pedestrian
        let idx: [usize; BLOCK] = std::array::from_fn(|p| start + p.min(np - 1));
        h.iter_mut().for_each(|v| *v = 0.0);
        for t in 0..OBS_LEN {
            for (p, &i) in idx.iter().enumerate() {
                x[p * IN_DIM..(p + 1) * IN_DIM]
                    .copy_from_slice(&features[i][t * IN_DIM..(t + 1) * IN_DIM]);
            }
            gru_block::<FMA>(&enc, &x, IN_DIM, &mut h, hd, &mut gi, &mut gh);
            for p in 0..BLOCK {
                let dst = (p * OBS_LEN + t) * hd;
                e[dst..dst + hd].copy_from_slice(&h[p * hd..(p + 1) * hd]);
            }
        }
        // W_a E_t for all (p, t): BLOCK rows at a time
        for t in 0..OBS_LEN {
            for p in 0..BLOCK {
                let src = (p * OBS_LEN + t) * hd;
                cat[p * hd..(p + 1) * hd].copy_from_slice(&e[src..src + hd]);
            }
            matmul_t::<FMA>(&f.att_wt, None, &cat[..BLOCK * hd], hd, &mut a, hd);
            for p in 0..BLOCK {
                let dst = (p * OBS_LEN + t) * hd;
                ew[dst..dst + hd].copy_from_slice(&a[p * hd..(p + 1) * hd]);
            }
        }
        prev.iter_mut().for_each(|v| *v = 0.0);
        let mut steps = [[StepOut::default(); PRED_LEN]; BLOCK];
        #[allow(clippy::needless_range_loop)] // k indexes the second dimension of `steps`
        for k in 0..PRED_LEN {
            gru_block::<FMA>(&dec, &prev, DEC_IN, &mut h, hd, &mut gi, &mut gh);
            for p in 0..BLOCK {
                let hp = &h[p * hd..(p + 1) * hd];
                let mut score = [0f32; OBS_LEN];
                let mut mx = f32::NEG_INFINITY;
                for (t, sc) in score.iter_mut().enumerate() {
                    let src = (p * OBS_LEN + t) * hd;
                    *sc = dot(hp, &ew[src..src + hd]);
                    mx = mx.max(*sc);
                }
                let mut z = 0.0;
                for sc in &mut score {
                    *sc = (*sc - mx).exp();
                    z += *sc;
                }
                let c = &mut cat[p * 2 * hd..(p + 1) * 2 * hd];
                c[..hd].copy_from_slice(hp);
                let ctx = &mut c[hd..];
                ctx.iter_mut().for_each(|v| *v = 0.0);
                for (t, sc) in score.iter().enumerate() {
                    let al = sc / z;
                    let src = (p * OBS_LEN + t) * hd;
                    for (cv, ev) in ctx.iter_mut().zip(&e[src..src + hd]) {
                        *cv += al * ev;
                    }
                }
            }
            matmul_t::<FMA>(&f.comb_wt, Some(&w.comb_b), &cat, 2 * hd, &mut a, hd);
            tanh_inplace(&mut a);
            // 5 outputs: row-major dot products vectorise better than the transposed form
            for p in 0..BLOCK {
                let ap = &a[p * hd..(p + 1) * hd];
                for j in 0..OUT_DIM {
                    o[p * OUT_DIM + j] = w.out_b[j] + dot(&w.out_w[j * hd..(j + 1) * hd], ap);
                }
            }
            for p in 0..BLOCK {
                let o = &o[p * OUT_DIM..(p + 1) * OUT_DIM];
                let cv = cv_step_m[idx[p]];
                let mean = [cv * (k + 1) as f32 + pos_scale_m * o[0], pos_scale_m * o[1]];
                steps[p][k] = StepOut {
                    mean,
                    chol: [
                        pos_scale_m * (softplus(o[2]) + f.min_diag),
                        pos_scale_m * o[3],
                        pos_scale_m * (softplus(o[4]) + f.min_diag),
                    ],
                };
                prev[p * DEC_IN] = mean[0] / pos_scale_m;
                prev[p * DEC_IN + 1] = mean[1] / pos_scale_m;
            }
        }
        out.extend_from_slice(&steps[..np]);
    }
    out
}
