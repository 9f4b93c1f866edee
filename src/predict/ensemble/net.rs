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
/// Added to the softplus diagonal of the Cholesky factor (in units of `pos_scale_m`).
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

/// `y = W x + b` for `W` of shape `(y.len(), x.len())`.
#[inline(always)]
fn matvec(w: &[f32], b: Option<&[f32]>, x: &[f32], y: &mut [f32]) {
    let n = x.len();
    for (o, yo) in y.iter_mut().enumerate() {
        *yo = dot(&w[o * n..(o + 1) * n], x) + b.map_or(0.0, |b| b[o]);
    }
}

/// `y = W x + b` with `wt = W^T` stored `(x.len(), y.len())` row-major: an axpy per input,
/// which vectorises over the outputs without horizontal sums.
#[inline(always)]
fn matvec_t(wt: &[f32], b: Option<&[f32]>, x: &[f32], y: &mut [f32]) {
    let m = y.len();
    match b {
        Some(b) => y.copy_from_slice(&b[..m]),
        None => y.iter_mut().for_each(|v| *v = 0.0),
    }
    for (i, &xi) in x.iter().enumerate() {
        let row = &wt[i * m..(i + 1) * m];
        for (yo, wo) in y.iter_mut().zip(row) {
            *yo += xi * wo;
        }
    }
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
    out_wt: Vec<f32>,
    w: MemberWeights,
}

impl FastWeights {
    pub fn new(w: &MemberWeights) -> Self {
        let h = w.hidden;
        FastWeights {
            hidden: h,
            enc_wt_ih: transpose(&w.enc_w_ih, 3 * h, IN_DIM),
            enc_wt_hh: transpose(&w.enc_w_hh, 3 * h, h),
            dec_wt_ih: transpose(&w.dec_w_ih, 3 * h, DEC_IN),
            dec_wt_hh: transpose(&w.dec_w_hh, 3 * h, h),
            att_wt: transpose(&w.att_w, h, h),
            comb_wt: transpose(&w.comb_w, h, 2 * h),
            out_wt: transpose(&w.out_w, OUT_DIM, h),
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

impl Gru<'_> {
    /// One step; `w_ih` / `w_hh` are transposed.
    #[inline(always)]
    fn step(&self, x: &[f32], h: &mut [f32], gi: &mut [f32], gh: &mut [f32]) {
        let hd = h.len();
        matvec_t(self.w_ih, Some(self.b_ih), x, gi);
        matvec_t(self.w_hh, Some(self.b_hh), h, gh);
        // gi[..2hd] <- sigmoid(gi + gh) = [r; z]
        for j in 0..2 * hd {
            gi[j] += gh[j];
        }
        sigmoid_inplace(&mut gi[..2 * hd]);
        let (rz, n) = gi.split_at_mut(2 * hd);
        for j in 0..hd {
            n[j] += rz[j] * gh[2 * hd + j];
        }
        tanh_inplace(n);
        for j in 0..hd {
            let z = rz[hd + j];
            h[j] = (1.0 - z) * n[j] + z * h[j];
        }
    }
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
    forward_generic(w, features, cv_step_m, pos_scale_m)
}

/// [`forward_generic`] compiled for AVX2 (same arithmetic, same bits: no FMA contraction).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn forward_avx2(
    w: &FastWeights,
    features: &[[f32; OBS_LEN * IN_DIM]],
    cv_step_m: &[f32],
    pos_scale_m: f32,
) -> Vec<[StepOut; PRED_LEN]> {
    forward_generic(w, features, cv_step_m, pos_scale_m)
}

#[inline(always)]
fn forward_generic(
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
    let mut gi = vec![0f32; 3 * hd];
    let mut gh = vec![0f32; 3 * hd];
    let mut e = vec![0f32; OBS_LEN * hd];
    let mut ew = vec![0f32; OBS_LEN * hd];
    let mut h = vec![0f32; hd];
    let mut cat = vec![0f32; 2 * hd];
    let mut a = vec![0f32; hd];
    let mut o = [0f32; OUT_DIM];
    let mut out = Vec::with_capacity(features.len());
    for (feat, &cv) in features.iter().zip(cv_step_m) {
        h.iter_mut().for_each(|x| *x = 0.0);
        for t in 0..OBS_LEN {
            enc.step(
                &feat[t * IN_DIM..(t + 1) * IN_DIM],
                &mut h,
                &mut gi,
                &mut gh,
            );
            e[t * hd..(t + 1) * hd].copy_from_slice(&h);
        }
        for t in 0..OBS_LEN {
            matvec(
                &w.att_w,
                None,
                &e[t * hd..(t + 1) * hd],
                &mut ew[t * hd..(t + 1) * hd],
            );
        }
        let mut prev = [0f32; DEC_IN];
        let mut steps = [StepOut::default(); PRED_LEN];
        for (k, step) in steps.iter_mut().enumerate() {
            dec.step(&prev, &mut h, &mut gi, &mut gh);
            let mut score = [0f32; OBS_LEN];
            let mut mx = f32::NEG_INFINITY;
            for t in 0..OBS_LEN {
                score[t] = dot(&h, &ew[t * hd..(t + 1) * hd]);
                mx = mx.max(score[t]);
            }
            let mut z = 0.0;
            for s in &mut score {
                *s = (*s - mx).exp();
                z += *s;
            }
            cat[..hd].copy_from_slice(&h);
            let ctx = &mut cat[hd..];
            ctx.iter_mut().for_each(|x| *x = 0.0);
            for t in 0..OBS_LEN {
                let al = score[t] / z;
                for (c, ev) in ctx.iter_mut().zip(&e[t * hd..(t + 1) * hd]) {
                    *c += al * ev;
                }
            }
            matvec_t(&f.comb_wt, Some(&w.comb_b), &cat, &mut a);
            tanh_inplace(&mut a);
            matvec_t(&f.out_wt, Some(&w.out_b), &a, &mut o);
            let mean = [cv * (k + 1) as f32 + pos_scale_m * o[0], pos_scale_m * o[1]];
            *step = StepOut {
                mean,
                chol: [
                    pos_scale_m * (softplus(o[2]) + MIN_DIAG),
                    pos_scale_m * o[3],
                    pos_scale_m * (softplus(o[4]) + MIN_DIAG),
                ],
            };
            prev = [mean[0] / pos_scale_m, mean[1] / pos_scale_m];
        }
        out.push(steps);
    }
    out
}
