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
//! - with neighbours (`TrainConfig::neighbours` > 0): each of the `K` nearest other pedestrians
//!   at the last observed step (see `features::neighbour_features`) goes through a small MLP,
//!   `phi_j = relu(W_2 relu(W_1 g_j + b_1) + b_2)`; the elementwise maximum over the neighbours
//!   present (0 without any) times `W_3` is added to the decoder's initial state `E_8`
//!   ([`SocialWeights`]).
//!
//! GRU gates follow PyTorch / candle: `r = s(W_ir x + b_ir + W_hr h + b_hr)`,
//! `z = s(W_iz x + b_iz + W_hz h + b_hz)`, `n = tanh(W_in x + b_in + r (W_hn h + b_hn))`,
//! `h' = (1 - z) n + z h`, weights stacked `[r; z; n]`.

use crate::data::{OBS_LEN, PRED_LEN};

use super::features::{IN_DIM, NB_DIM};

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

/// Width of the social encoder's layers.
pub const SOCIAL_HIDDEN: usize = 32;

/// Tensor names and shapes of the social encoder for hidden size `h` (after
/// [`param_shapes`] in a file of a model with neighbours).
pub fn social_shapes(h: usize) -> Vec<(&'static str, Vec<usize>)> {
    vec![
        ("soc.w1", vec![SOCIAL_HIDDEN, NB_DIM]),
        ("soc.b1", vec![SOCIAL_HIDDEN]),
        ("soc.w2", vec![SOCIAL_HIDDEN, SOCIAL_HIDDEN]),
        ("soc.b2", vec![SOCIAL_HIDDEN]),
        ("soc.w3", vec![h, SOCIAL_HIDDEN]),
    ]
}

/// Every tensor of a member: [`param_shapes`], then [`social_shapes`] when `social`.
pub fn all_shapes(h: usize, social: bool) -> Vec<(&'static str, Vec<usize>)> {
    let mut v = param_shapes(h);
    if social {
        v.extend(social_shapes(h));
    }
    v
}

/// The social encoder's weights (see the module documentation), row-major `(out, in)`.
#[derive(Debug, Clone, PartialEq)]
pub struct SocialWeights {
    pub w1: Vec<f32>,
    pub b1: Vec<f32>,
    pub w2: Vec<f32>,
    pub b2: Vec<f32>,
    pub w3: Vec<f32>,
}

/// The social encoder with transposed weights (`(in, out)`), so that each layer is a sum of
/// contiguous rows scaled by its inputs (vectorises in the instruction set of the caller).
#[derive(Debug, Clone, PartialEq)]
struct SocialT {
    w1t: Vec<f32>,
    w2t: Vec<f32>,
    w3t: Vec<f32>,
}

impl SocialT {
    fn new(sw: &SocialWeights, hd: usize) -> Self {
        SocialT {
            w1t: transpose(&sw.w1, SOCIAL_HIDDEN, NB_DIM),
            w2t: transpose(&sw.w2, SOCIAL_HIDDEN, SOCIAL_HIDDEN),
            w3t: transpose(&sw.w3, hd, SOCIAL_HIDDEN),
        }
    }

    /// `W_3 max_j phi_j` of one pedestrian added to `out` (`hd` values): `feats` holds
    /// `mask.len()` neighbours of `NB_DIM` features, `mask[j]` is 1 where neighbour `j` is
    /// present. Inputs are taken in a fixed order.
    #[inline(always)]
    fn add_offset(&self, sw: &SocialWeights, feats: &[f32], mask: &[f32], out: &mut [f32]) {
        let mut pool = [0f32; SOCIAL_HIDDEN];
        for (g, &m) in feats.chunks_exact(NB_DIM).zip(mask) {
            if m <= 0.0 {
                continue;
            }
            let mut h1: [f32; SOCIAL_HIDDEN] = std::array::from_fn(|i| sw.b1[i]);
            for (&x, row) in g.iter().zip(self.w1t.chunks_exact(SOCIAL_HIDDEN)) {
                axpy(&mut h1, x, row);
            }
            let mut h2: [f32; SOCIAL_HIDDEN] = std::array::from_fn(|i| sw.b2[i]);
            for (&x, row) in h1.iter().zip(self.w2t.chunks_exact(SOCIAL_HIDDEN)) {
                axpy(&mut h2, x.max(0.0), row);
            }
            for (pl, v) in pool.iter_mut().zip(h2) {
                *pl = pl.max(v);
            }
        }
        let hd = out.len();
        for (&x, row) in pool.iter().zip(self.w3t.chunks_exact(hd)) {
            axpy(out, x, row);
        }
    }
}

/// `y += a x` (same length).
#[inline(always)]
fn axpy(y: &mut [f32], a: f32, x: &[f32]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += a * xi;
    }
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
    /// The social encoder of a model with neighbours.
    pub social: Option<SocialWeights>,
}

impl MemberWeights {
    /// Build from named tensors (in [`all_shapes`] order), checking every shape.
    pub fn from_named(
        hidden: usize,
        social: bool,
        mut get: impl FnMut(&str, &[usize]) -> Result<Vec<f32>, String>,
    ) -> Result<Self, String> {
        let shapes = all_shapes(hidden, social);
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
            social: social.then(|| SocialWeights {
                w1: next(),
                b1: next(),
                w2: next(),
                b2: next(),
                w3: next(),
            }),
        })
    }

    /// Seeded initialisation (`ChaCha8Rng(seed)`): PyTorch's uniform `+-1/sqrt(fan_in)`,
    /// the output layer scaled by 0.1 so that a fresh member starts near the
    /// constant-velocity prior.
    pub fn random(hidden: usize, seed: u64) -> Self {
        Self::random_with(hidden, false, seed)
    }

    /// [`MemberWeights::random`], with a social encoder when `social` (drawn after the other
    /// tensors, so those are the same as without it; `soc.w3` scaled by 0.1 like the output
    /// layer, so the neighbours start with a small effect).
    pub fn random_with(hidden: usize, social: bool, seed: u64) -> Self {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut get = |name: &str, shape: &[usize]| -> Result<Vec<f32>, String> {
            let n: usize = shape.iter().product();
            let fan_in = match name {
                _ if shape.len() == 2 => shape[1],
                "soc.b1" => NB_DIM,
                "soc.b2" => SOCIAL_HIDDEN,
                _ => hidden,
            };
            let mut bound = 1.0 / (fan_in as f32).sqrt();
            if name.starts_with("out.") || name == "soc.w3" {
                bound *= 0.1;
            }
            Ok((0..n).map(|_| rng.random_range(-bound..bound)).collect())
        };
        // every shape is generated to match, so this cannot fail
        Self::from_named(hidden, social, &mut get).unwrap_or_else(|e| unreachable!("{e}"))
    }

    /// The tensors in [`all_shapes`] order.
    pub fn named(&self) -> Vec<(&'static str, Vec<usize>, &[f32])> {
        let mut data: Vec<&[f32]> = vec![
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
        if let Some(sw) = &self.social {
            data.extend([&sw.w1[..], &sw.b1, &sw.w2, &sw.b2, &sw.w3]);
        }
        all_shapes(self.hidden, self.social.is_some())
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
    social_t: Option<SocialT>,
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
            social_t: w.social.as_ref().map(|sw| SocialT::new(sw, h)),
            w: w.clone(),
        }
    }
}

/// Coefficients of the degree-5 polynomial for `exp(f)` on `|f| <= ln 2 / 2`, fitted for the
/// least maximum relative error (7.5e-8; the degree-6 Taylor polynomial has 1.6e-7), lowest
/// power first.
const EXP_POLY: [f32; 6] = [
    1.000_000_1,
    0.999_999_7,
    0.499_988_94,
    0.166_675_75,
    0.041_915_38,
    0.008_297_621,
];

/// `ln 2` split for the range reduction of [`exp_approx`]: `LN2_HI` has 9 significant bits, so
/// `n * LN2_HI` is exact for `|n| <= 2^15`.
const LN2_HI: f32 = 0.693_359_4;
const LN2_LO: f32 = -2.121_944_4e-4;

/// `exp(x)` for `x` in f32 range, relative error below 3e-7 (the polynomial's 7.5e-8 plus f32
/// rounding), written with basic arithmetic only so that loops over it vectorise
/// (`2^n * exp(f)`, `n = round(x / ln 2)`, [`EXP_POLY`] for `exp(f)`).
#[inline(always)]
pub fn exp_approx(x: f32) -> f32 {
    let x = x.clamp(-87.0, 88.0);
    // round to nearest, ties to even (one `vroundps` where SSE4.1 is enabled)
    let n = (x * std::f32::consts::LOG2_E).round_ties_even();
    // Cody-Waite reduction: `n * LN2_HI` is exact, so `f` keeps its accuracy for large |x|
    let f = (x - n * LN2_HI) - n * LN2_LO; // |f| <= ln2 / 2 (+ rounding)
    let c = EXP_POLY;
    let p = c[0] + f * (c[1] + f * (c[2] + f * (c[3] + f * (c[4] + f * c[5]))));
    // SAFETY: `x` is clamped to [-87, 88], so `n` is an integer in [-126, 127]: in range of
    // i32 and not NaN. (`as i32` is the same value but saturating, which costs compares and
    // blends in the vectorised loops.)
    let ni: i32 = unsafe { n.to_int_unchecked() };
    let bits = ((ni + 127) as u32) << 23;
    p * f32::from_bits(bits)
}

#[inline(always)]
fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + exp_approx(-x))
}

#[inline(always)]
fn tanh(x: f32) -> f32 {
    1.0 - 2.0 / (exp_approx(2.0 * x) + 1.0)
}

/// `tanh` (with `TANH`) or `sigmoid` of every element, in place.
#[inline(always)]
fn activation_inplace<const FMA: bool, const TANH: bool>(v: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if FMA {
        // SAFETY: `FMA` paths run only after AVX2 + FMA detection (see `matmul_t`).
        unsafe { activation_fma::<TANH>(v) };
        return;
    }
    for x in v {
        *x = if TANH { tanh(*x) } else { sigmoid(*x) };
    }
}

/// `exp` of 8 lanes with AVX2 + FMA: the polynomial of [`exp_approx`] in fused multiply-adds.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn exp8(x: std::arch::x86_64::__m256) -> std::arch::x86_64::__m256 {
    use std::arch::x86_64::*;
    let a = _mm256_max_ps(
        _mm256_min_ps(x, _mm256_set1_ps(88.0)),
        _mm256_set1_ps(-87.0),
    );
    let t = _mm256_mul_ps(a, _mm256_set1_ps(std::f32::consts::LOG2_E));
    let n = _mm256_round_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(t);
    let f = _mm256_fnmadd_ps(n, _mm256_set1_ps(LN2_HI), a);
    let f = _mm256_fnmadd_ps(n, _mm256_set1_ps(LN2_LO), f);
    let mut p = _mm256_set1_ps(EXP_POLY[5]);
    for k in (0..5).rev() {
        p = _mm256_fmadd_ps(p, f, _mm256_set1_ps(EXP_POLY[k]));
    }
    let bits = _mm256_slli_epi32::<23>(_mm256_add_epi32(
        _mm256_cvtps_epi32(n),
        _mm256_set1_epi32(127),
    ));
    _mm256_mul_ps(p, _mm256_castsi256_ps(bits))
}

/// `1 / d` of 8 lanes: `rcp` plus one Newton step (relative error about 2^-22), which keeps the
/// divider, the bottleneck of the gate loops, out of the way.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn recip8(d: std::arch::x86_64::__m256) -> std::arch::x86_64::__m256 {
    use std::arch::x86_64::*;
    let r0 = _mm256_rcp_ps(d);
    _mm256_mul_ps(r0, _mm256_fnmadd_ps(d, r0, _mm256_set1_ps(2.0)))
}

/// `sigmoid(x) = 1 / (1 + exp(-x))` of 8 lanes.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn sigmoid8(x: std::arch::x86_64::__m256) -> std::arch::x86_64::__m256 {
    use std::arch::x86_64::*;
    let e = exp8(_mm256_sub_ps(_mm256_setzero_ps(), x));
    recip8(_mm256_add_ps(e, _mm256_set1_ps(1.0)))
}

/// `tanh(x) = 1 - 2 / (exp(2 x) + 1)` of 8 lanes.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn tanh8(x: std::arch::x86_64::__m256) -> std::arch::x86_64::__m256 {
    use std::arch::x86_64::*;
    let two = _mm256_set1_ps(2.0);
    let e = exp8(_mm256_mul_ps(two, x));
    let r = recip8(_mm256_add_ps(e, _mm256_set1_ps(1.0)));
    _mm256_fnmadd_ps(two, r, _mm256_set1_ps(1.0))
}

/// `sigmoid` (or `tanh` when `TANH`) in place with AVX2 + FMA: the same formulas as the portable
/// loops through [`sigmoid8`] / [`tanh8`]. Results differ from the portable path in the last bits.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn activation_fma<const TANH: bool>(v: &mut [f32]) {
    use std::arch::x86_64::*;
    let mut chunks = v.chunks_exact_mut(8);
    for c in &mut chunks {
        // SAFETY: `c` holds exactly 8 floats.
        unsafe {
            let x = _mm256_loadu_ps(c.as_ptr());
            let y = if TANH { tanh8(x) } else { sigmoid8(x) };
            _mm256_storeu_ps(c.as_mut_ptr(), y);
        }
    }
    for x in chunks.into_remainder() {
        *x = if TANH { tanh(*x) } else { sigmoid(*x) };
    }
}

/// The GRU gates of one pedestrian in one pass (AVX2 + FMA): `gi`, `gh` are `W_i x + b_i` and
/// `W_h h + b_h` stacked `[r; z; n]`, `h` is updated in place. Same formulas as the portable
/// loops in [`gru_block`]; `hd` must be a multiple of 8.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn gru_gates_fma(gi: &[f32], gh: &[f32], h: &mut [f32], hd: usize) {
    use std::arch::x86_64::*;
    assert!(hd.is_multiple_of(8) && gi.len() >= 3 * hd && gh.len() >= 3 * hd && h.len() >= hd);
    let (pi, ph, hp) = (gi.as_ptr(), gh.as_ptr(), h.as_mut_ptr());
    for j in (0..hd).step_by(8) {
        // SAFETY: j + 8 <= hd and every offset is below 3 hd (asserted above).
        unsafe {
            let r = sigmoid8(_mm256_add_ps(
                _mm256_loadu_ps(pi.add(j)),
                _mm256_loadu_ps(ph.add(j)),
            ));
            let z = sigmoid8(_mm256_add_ps(
                _mm256_loadu_ps(pi.add(hd + j)),
                _mm256_loadu_ps(ph.add(hd + j)),
            ));
            let n = tanh8(_mm256_fmadd_ps(
                r,
                _mm256_loadu_ps(ph.add(2 * hd + j)),
                _mm256_loadu_ps(pi.add(2 * hd + j)),
            ));
            let hv = _mm256_loadu_ps(hp.add(j));
            // (1 - z) n + z h = n + z (h - n)
            let out = _mm256_fmadd_ps(z, _mm256_sub_ps(hv, n), n);
            _mm256_storeu_ps(hp.add(j), out);
        }
    }
}

/// `log(1 + exp(x))`, stable, without libm calls: `max(x, 0) + ln(1 + e)` with
/// `e = exp(-|x|)` in (0, 1] from [`exp_approx`] and `ln(1 + e) = 2 atanh(e / (2 + e))` by its
/// odd series up to the 11th power (`s = e / (2 + e) <= 1/3`, truncation below 5e-8).
#[inline]
pub fn softplus(x: f32) -> f32 {
    let e = exp_approx(-x.abs());
    let s = e / (2.0 + e);
    let s2 = s * s;
    let series =
        1.0 + s2 * (1.0 / 3.0 + s2 * (1.0 / 5.0 + s2 * (1.0 / 7.0 + s2 * (1.0 / 9.0 + s2 / 11.0))));
    x.max(0.0) + 2.0 * s * series
}

struct Gru<'a> {
    w_ih: &'a [f32],
    w_hh: &'a [f32],
    b_ih: &'a [f32],
    b_hh: &'a [f32],
}

/// The social input of a batch of pedestrians: pedestrian `p` has `k` neighbour slots,
/// features `feats[p * k * NB_DIM..(p + 1) * k * NB_DIM]` and mask `mask[p * k..(p + 1) * k]`
/// (see `features::neighbour_features`).
#[derive(Debug, Clone, Copy)]
pub struct NeighbourInput<'a> {
    pub k: usize,
    pub feats: &'a [f32],
    pub mask: &'a [f32],
}

/// Forward pass of one member for a batch of pedestrians: `features[p]` are the network
/// inputs, `cv_step_m[p]` the constant-velocity displacement per step (`speed * dt`),
/// `pos_scale_m` the position scale, `nb` the neighbours (used by a member with a social
/// encoder; without them such a member sees none). Returns `PRED_LEN` outputs per pedestrian.
pub fn forward(
    w: &MemberWeights,
    features: &[[f32; OBS_LEN * IN_DIM]],
    cv_step_m: &[f32],
    pos_scale_m: f32,
    nb: Option<NeighbourInput<'_>>,
) -> Vec<[StepOut; PRED_LEN]> {
    forward_fast(&FastWeights::new(w), features, cv_step_m, pos_scale_m, nb)
}

/// [`forward`] with pre-transposed weights (what the ensemble keeps after loading).
pub fn forward_fast(
    w: &FastWeights,
    features: &[[f32; OBS_LEN * IN_DIM]],
    cv_step_m: &[f32],
    pos_scale_m: f32,
    nb: Option<NeighbourInput<'_>>,
) -> Vec<[StepOut; PRED_LEN]> {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU supports the features `forward_avx2` is compiled for (checked above).
        return unsafe { forward_avx2(w, features, cv_step_m, pos_scale_m, nb) };
    }
    forward_generic::<false>(w, features, cv_step_m, pos_scale_m, nb)
}

/// The social encoder's offsets of the decoder's initial state, `n * hidden` values (`None`
/// for a member without one). Pedestrians without neighbour input get zero.
#[inline(always)]
fn social_offsets(f: &FastWeights, n: usize, nb: Option<NeighbourInput<'_>>) -> Option<Vec<f32>> {
    let (sw, st) = (f.w.social.as_ref()?, f.social_t.as_ref()?);
    let hd = f.w.hidden;
    let mut out = vec![0f32; n * hd];
    if let Some(nb) = nb {
        for (p, o) in out.chunks_exact_mut(hd).enumerate() {
            let g = &nb.feats[p * nb.k * NB_DIM..(p + 1) * nb.k * NB_DIM];
            st.add_offset(sw, g, &nb.mask[p * nb.k..(p + 1) * nb.k], o);
        }
    }
    Some(out)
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
    nb: Option<NeighbourInput<'_>>,
) -> Vec<[StepOut; PRED_LEN]> {
    forward_generic::<true>(w, features, cv_step_m, pos_scale_m, nb)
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
    #[cfg(target_arch = "x86_64")]
    if FMA {
        // SAFETY: `FMA` is only instantiated from `forward_avx2`, which runs after AVX2 and FMA
        // were detected; the kernel checks every slice length itself and leaves the columns
        // past the last 16-wide tile to `matmul_tail`, as below.
        unsafe { matmul_t_fma(wt, b, x, n, y, m) };
        return;
    }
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
                    a[l] += xv * w[l];
                }
            }
        }
        for (p, a) in acc.iter().enumerate() {
            y[p * m + ob..p * m + ob + LANES].copy_from_slice(a);
        }
        ob += LANES;
    }
    matmul_tail(wt, b, x, n, y, m, ob);
}

/// Outputs `ob..m` of [`matmul_t`], one at a time (the columns left over by the 16-wide tiles).
#[inline(always)]
fn matmul_tail(
    wt: &[f32],
    b: Option<&[f32]>,
    x: &[f32],
    n: usize,
    y: &mut [f32],
    m: usize,
    ob: usize,
) {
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

/// [`matmul_t`] with AVX2 + FMA intrinsics: the `BLOCK x 16` output tile lives in eight
/// registers for the whole input loop (the portable loop above, compiled for AVX2, kept
/// reloading its row pointers from the stack). Same operations in the same order as the
/// portable loop, but each multiply-add fused (one rounding instead of two), so the results
/// differ from the portable path in the last bits; each path is deterministic.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn matmul_t_fma(
    wt: &[f32],
    b: Option<&[f32]>,
    x: &[f32],
    n: usize,
    y: &mut [f32],
    m: usize,
) {
    use std::arch::x86_64::*;
    const _: () = assert!(BLOCK == 4 && LANES == 16);
    assert!(wt.len() >= n * m && x.len() >= BLOCK * n && y.len() >= BLOCK * m);
    if let Some(b) = b {
        assert!(b.len() >= m);
    }
    let wp = wt.as_ptr();
    let xp = x.as_ptr();
    let yp = y.as_mut_ptr();
    let mut ob = 0;
    while ob + LANES <= m {
        // SAFETY: every offset below is < the lengths asserted above (i < n, ob + 16 <= m).
        unsafe {
            let (b0, b1) = match b {
                Some(b) => (
                    _mm256_loadu_ps(b.as_ptr().add(ob)),
                    _mm256_loadu_ps(b.as_ptr().add(ob + 8)),
                ),
                None => (_mm256_setzero_ps(), _mm256_setzero_ps()),
            };
            let (mut a00, mut a01, mut a10, mut a11) = (b0, b1, b0, b1);
            let (mut a20, mut a21, mut a30, mut a31) = (b0, b1, b0, b1);
            for i in 0..n {
                let w0 = _mm256_loadu_ps(wp.add(i * m + ob));
                let w1 = _mm256_loadu_ps(wp.add(i * m + ob + 8));
                let x0 = _mm256_broadcast_ss(&*xp.add(i));
                a00 = _mm256_fmadd_ps(x0, w0, a00);
                a01 = _mm256_fmadd_ps(x0, w1, a01);
                let x1 = _mm256_broadcast_ss(&*xp.add(n + i));
                a10 = _mm256_fmadd_ps(x1, w0, a10);
                a11 = _mm256_fmadd_ps(x1, w1, a11);
                let x2 = _mm256_broadcast_ss(&*xp.add(2 * n + i));
                a20 = _mm256_fmadd_ps(x2, w0, a20);
                a21 = _mm256_fmadd_ps(x2, w1, a21);
                let x3 = _mm256_broadcast_ss(&*xp.add(3 * n + i));
                a30 = _mm256_fmadd_ps(x3, w0, a30);
                a31 = _mm256_fmadd_ps(x3, w1, a31);
            }
            _mm256_storeu_ps(yp.add(ob), a00);
            _mm256_storeu_ps(yp.add(ob + 8), a01);
            _mm256_storeu_ps(yp.add(m + ob), a10);
            _mm256_storeu_ps(yp.add(m + ob + 8), a11);
            _mm256_storeu_ps(yp.add(2 * m + ob), a20);
            _mm256_storeu_ps(yp.add(2 * m + ob + 8), a21);
            _mm256_storeu_ps(yp.add(3 * m + ob), a30);
            _mm256_storeu_ps(yp.add(3 * m + ob + 8), a31);
        }
        ob += LANES;
    }
    matmul_tail(wt, b, x, n, y, m, ob);
}

/// Attention of one pedestrian at one decoder step (AVX2 + FMA), the same formulas as the
/// portable loops of [`attend`]: the 8 scores `d . (W_a E_t)` as one vector
/// (`ewt` is `W_a E_t` stored `(hd, 8)`), their softmax, and `a += sum_t alpha_t (W_cc E_t)`
/// (`ce` stored `(8, hd)`) with the accumulators in registers. `hd` must be a multiple of 8.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn attention_fma(d: &[f32], ewt: &[f32], ce: &[f32], a: &mut [f32], hd: usize) {
    use std::arch::x86_64::*;
    const _: () = assert!(OBS_LEN == 8);
    assert!(hd.is_multiple_of(8) && d.len() >= hd && ewt.len() >= 8 * hd && ce.len() >= 8 * hd);
    assert!(a.len() >= hd);
    // SAFETY: every offset below is within the lengths asserted above.
    unsafe {
        let (dp, wp, cp, ap) = (d.as_ptr(), ewt.as_ptr(), ce.as_ptr(), a.as_mut_ptr());
        let mut acc = [_mm256_setzero_ps(); 4];
        for j in (0..hd).step_by(4) {
            for (q, av) in acc.iter_mut().enumerate() {
                let hj = _mm256_broadcast_ss(&*dp.add(j + q));
                *av = _mm256_fmadd_ps(hj, _mm256_loadu_ps(wp.add((j + q) * 8)), *av);
            }
        }
        let s = _mm256_add_ps(_mm256_add_ps(acc[0], acc[1]), _mm256_add_ps(acc[2], acc[3]));
        // horizontal max and sum, every lane holding the result
        let hmax = |v: __m256| {
            let m = _mm256_max_ps(v, _mm256_permute2f128_ps::<1>(v, v));
            let m = _mm256_max_ps(m, _mm256_shuffle_ps::<0b0100_1110>(m, m));
            _mm256_max_ps(m, _mm256_shuffle_ps::<0b1011_0001>(m, m))
        };
        let hsum = |v: __m256| {
            let m = _mm256_add_ps(v, _mm256_permute2f128_ps::<1>(v, v));
            let m = _mm256_add_ps(m, _mm256_shuffle_ps::<0b0100_1110>(m, m));
            _mm256_add_ps(m, _mm256_shuffle_ps::<0b1011_0001>(m, m))
        };
        let e = exp8(_mm256_sub_ps(s, hmax(s)));
        let alpha = _mm256_div_ps(e, hsum(e));
        let mut al = [0f32; 8];
        _mm256_storeu_ps(al.as_mut_ptr(), alpha);
        for c in (0..hd).step_by(8) {
            let mut v = _mm256_loadu_ps(ap.add(c));
            for (t, &at) in al.iter().enumerate() {
                v = _mm256_fmadd_ps(_mm256_set1_ps(at), _mm256_loadu_ps(cp.add(t * hd + c)), v);
            }
            _mm256_storeu_ps(ap.add(c), v);
        }
    }
}

/// One GRU step for a block: `x` is `(BLOCK, n)`, `h` `(BLOCK, hd)`. With `h_zero` the state
/// is known to be zero (the first encoder step), so `W_hh h + b_hh` is `b_hh` exactly and the
/// product is skipped.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn gru_block<const FMA: bool>(
    g: &Gru<'_>,
    x: &[f32],
    n: usize,
    h: &mut [f32],
    h_zero: bool,
    hd: usize,
    gi: &mut [f32],
    gh: &mut [f32],
) {
    matmul_t::<FMA>(g.w_ih, Some(g.b_ih), x, n, gi, 3 * hd);
    if h_zero {
        for row in gh[..BLOCK * 3 * hd].chunks_exact_mut(3 * hd) {
            row.copy_from_slice(&g.b_hh[..3 * hd]);
        }
    } else {
        matmul_t::<FMA>(g.w_hh, Some(g.b_hh), h, hd, gh, 3 * hd);
    }
    #[cfg(target_arch = "x86_64")]
    if FMA && hd.is_multiple_of(8) {
        for p in 0..BLOCK {
            // SAFETY: `FMA` paths run only after AVX2 + FMA detection (see `matmul_t`).
            unsafe {
                gru_gates_fma(
                    &gi[p * 3 * hd..(p + 1) * 3 * hd],
                    &gh[p * 3 * hd..(p + 1) * 3 * hd],
                    &mut h[p * hd..(p + 1) * hd],
                    hd,
                )
            };
        }
        return;
    }
    for p in 0..BLOCK {
        let gi = &mut gi[p * 3 * hd..(p + 1) * 3 * hd];
        let gh = &gh[p * 3 * hd..(p + 1) * 3 * hd];
        let h = &mut h[p * hd..(p + 1) * hd];
        // iterators rather than indices, so that no bounds check keeps these loops scalar
        for (a, b) in gi[..2 * hd].iter_mut().zip(&gh[..2 * hd]) {
            *a += b;
        }
        activation_inplace::<FMA, false>(&mut gi[..2 * hd]);
        let (rz, nn) = gi.split_at_mut(2 * hd);
        let (r, z) = rz.split_at(hd);
        let nn = &mut nn[..hd];
        for ((nv, rv), ghn) in nn.iter_mut().zip(r).zip(&gh[2 * hd..3 * hd]) {
            *nv += rv * ghn;
        }
        activation_inplace::<FMA, true>(nn);
        for ((hv, zv), nv) in h.iter_mut().zip(z).zip(nn.iter()) {
            *hv = (1.0 - zv) * nv + zv * *hv;
        }
    }
}

/// Working memory of [`forward_generic`], allocated once per call and reused by every block
/// of `BLOCK` pedestrians (row `p` of each buffer is pedestrian `p` of the block).
struct Scratch {
    /// Input-side GRU gates `(BLOCK, 3 hd)`; also `W_cc E_t` on its way to `ce`.
    gi: Vec<f32>,
    /// Hidden-side GRU gates `(BLOCK, 3 hd)`.
    gh: Vec<f32>,
    /// `e[(p * OBS_LEN + t) * hd ..]`: encoder state t of pedestrian p.
    e: Vec<f32>,
    /// `ew[(p * hd + j) * OBS_LEN + t]`: `W_a E_t`, stored transposed so that the 8 scores of
    /// a decoder step are one vector accumulated over j.
    ew: Vec<f32>,
    /// GRU state `(BLOCK, hd)`: the encoder's, then the decoder's.
    h: Vec<f32>,
    /// Encoder input of one step `(BLOCK, IN_DIM)`.
    x: Vec<f32>,
    /// Encoder states of one step `(BLOCK, hd)`, gathered for the products.
    cat: Vec<f32>,
    /// `ce[(p * OBS_LEN + t) * hd ..]`: `W_cc E_t` (context half of the combination layer).
    ce: Vec<f32>,
    /// `(BLOCK, hd)`: `W_a E_t` of one encoder step, then the combination layer of a decoder
    /// step.
    a: Vec<f32>,
    /// The decoder input: the previous step's mean over the position scale.
    prev: [f32; BLOCK * DEC_IN],
}

impl Scratch {
    /// Zeroed buffers for hidden width `hd`.
    #[inline(always)]
    fn new(hd: usize) -> Self {
        Scratch {
            gi: vec![0f32; BLOCK * 3 * hd],
            gh: vec![0f32; BLOCK * 3 * hd],
            e: vec![0f32; BLOCK * OBS_LEN * hd],
            ew: vec![0f32; BLOCK * OBS_LEN * hd],
            h: vec![0f32; BLOCK * hd],
            x: vec![0f32; BLOCK * IN_DIM],
            cat: vec![0f32; BLOCK * hd],
            ce: vec![0f32; BLOCK * OBS_LEN * hd],
            a: vec![0f32; BLOCK * hd],
            prev: [0f32; BLOCK * DEC_IN],
        }
    }
}

/// The body of [`forward_fast`], for one instruction set: pedestrians go through the network
/// `BLOCK` at a time (encoder, attention keys, then the decoder steps).
#[inline(always)]
fn forward_generic<const FMA: bool>(
    f: &FastWeights,
    features: &[[f32; OBS_LEN * IN_DIM]],
    cv_step_m: &[f32],
    pos_scale_m: f32,
    nb: Option<NeighbourInput<'_>>,
) -> Vec<[StepOut; PRED_LEN]> {
    let w = &f.w;
    let offsets = social_offsets(f, features.len(), nb);
    let offsets = offsets.as_deref();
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
    let mut s = Scratch::new(w.hidden);
    let mut out = Vec::with_capacity(features.len());
    for start in (0..features.len()).step_by(BLOCK) {
        let np = BLOCK.min(features.len() - start);
        // pad a short block by repeating its last pedestrian
        let idx: [usize; BLOCK] = std::array::from_fn(|p| start + p.min(np - 1));
        encode_block::<FMA>(&enc, w.hidden, features, &idx, &mut s);
        if let Some(o) = offsets {
            // the social encoder's offset of the decoder's initial state (after the attention
            // keys' states `s.e` were stored, which it does not change)
            let hd = w.hidden;
            for (p, &i) in idx.iter().enumerate() {
                for (h, d) in s.h[p * hd..(p + 1) * hd].iter_mut().zip(&o[i * hd..]) {
                    *h += d;
                }
            }
        }
        attention_keys::<FMA>(f, &mut s);
        s.prev.iter_mut().for_each(|v| *v = 0.0);
        let cv_m: [f32; BLOCK] = std::array::from_fn(|p| cv_step_m[idx[p]]);
        let mut steps = [[StepOut::default(); PRED_LEN]; BLOCK];
        for k in 0..PRED_LEN {
            decode_step::<FMA>(f, &dec, &mut s);
            emit_step(f, &s.a, &mut s.prev, k, &cv_m, pos_scale_m, &mut steps);
        }
        out.extend_from_slice(&steps[..np]);
    }
    out
}

/// Run the encoder over the `OBS_LEN` observed steps of the pedestrians `idx` of `features`,
/// from a zero state, keeping every state in `s.e` (the last one stays in `s.h`).
#[inline(always)]
fn encode_block<const FMA: bool>(
    enc: &Gru<'_>,
    hd: usize,
    features: &[[f32; OBS_LEN * IN_DIM]],
    idx: &[usize; BLOCK],
    s: &mut Scratch,
) {
    s.h.iter_mut().for_each(|v| *v = 0.0);
    for t in 0..OBS_LEN {
        for (p, &i) in idx.iter().enumerate() {
            s.x[p * IN_DIM..(p + 1) * IN_DIM]
                .copy_from_slice(&features[i][t * IN_DIM..(t + 1) * IN_DIM]);
        }
        gru_block::<FMA>(
            enc,
            &s.x,
            IN_DIM,
            &mut s.h,
            t == 0,
            hd,
            &mut s.gi,
            &mut s.gh,
        );
        for p in 0..BLOCK {
            let dst = (p * OBS_LEN + t) * hd;
            s.e[dst..dst + hd].copy_from_slice(&s.h[p * hd..(p + 1) * hd]);
        }
    }
}

/// What the decoder steps need of the encoder states `s.e`: `W_a E_t` (into `s.ew`,
/// transposed) and `W_cc E_t` (into `s.ce`), for all (p, t), `BLOCK` rows at a time.
#[inline(always)]
fn attention_keys<const FMA: bool>(f: &FastWeights, s: &mut Scratch) {
    let hd = f.w.hidden;
    for t in 0..OBS_LEN {
        for p in 0..BLOCK {
            let src = (p * OBS_LEN + t) * hd;
            s.cat[p * hd..(p + 1) * hd].copy_from_slice(&s.e[src..src + hd]);
        }
        matmul_t::<FMA>(&f.att_wt, None, &s.cat[..BLOCK * hd], hd, &mut s.a, hd);
        // the context half of the combination layer, applied to each encoder state once:
        // W_cc c_k = sum_t alpha_t (W_cc E_t), so a decoder step needs 8 axpys instead of
        // a 64 x 64 product
        matmul_t::<FMA>(
            &f.comb_wt[hd * hd..],
            None,
            &s.cat[..BLOCK * hd],
            hd,
            &mut s.gi,
            hd,
        );
        for p in 0..BLOCK {
            let dst = (p * OBS_LEN + t) * hd;
            s.ce[dst..dst + hd].copy_from_slice(&s.gi[p * hd..(p + 1) * hd]);
        }
        store_transposed(&mut s.ew, &s.a, t, hd);
    }
}

/// `W_a E_t` of step `t` (`a`, `(BLOCK, hd)`) into `ew`, stored transposed,
/// `ew[(p * hd + j) * OBS_LEN + t]`, so that the 8 scores of a decoder step are one vector
/// accumulated over j.
#[inline(always)]
fn store_transposed(ew: &mut [f32], a: &[f32], t: usize, hd: usize) {
    for p in 0..BLOCK {
        for j in 0..hd {
            ew[(p * hd + j) * OBS_LEN + t] = a[p * hd + j];
        }
    }
}

/// One decoder step for the block: the GRU on `s.prev`, then the combination layer
/// `tanh(W_cd d_k + b_c + W_cc c_k)` with the attention context `c_k`, into `s.a`.
#[inline(always)]
fn decode_step<const FMA: bool>(f: &FastWeights, dec: &Gru<'_>, s: &mut Scratch) {
    let hd = f.w.hidden;
    gru_block::<FMA>(
        dec, &s.prev, DEC_IN, &mut s.h, false, hd, &mut s.gi, &mut s.gh,
    );
    // decoder half of the combination layer: a = W_cd d_k + b_c (+ the context below)
    matmul_t::<FMA>(
        &f.comb_wt[..hd * hd],
        Some(&f.w.comb_b),
        &s.h,
        hd,
        &mut s.a,
        hd,
    );
    for p in 0..BLOCK {
        attend::<FMA>(
            &s.h[p * hd..(p + 1) * hd],
            &s.ew[p * hd * OBS_LEN..(p + 1) * hd * OBS_LEN],
            &s.ce[p * OBS_LEN * hd..(p + 1) * OBS_LEN * hd],
            &mut s.a[p * hd..(p + 1) * hd],
            hd,
        );
    }
    activation_inplace::<FMA, true>(&mut s.a);
}

/// Attention of one pedestrian at one decoder step: the scores `d . (W_a E_t)` of the
/// decoder state `hp` (`ewp` is `W_a E_t` stored `(hd, 8)`), their softmax, and
/// `ap += sum_t alpha_t (W_cc E_t)` (`cep` stored `(8, hd)`). [`attention_fma`] where it
/// applies, otherwise the portable loops.
#[inline(always)]
fn attend<const FMA: bool>(hp: &[f32], ewp: &[f32], cep: &[f32], ap: &mut [f32], hd: usize) {
    #[cfg(target_arch = "x86_64")]
    if FMA && hd.is_multiple_of(8) {
        // SAFETY: `FMA` paths run only after AVX2 + FMA detection (see `matmul_t`).
        unsafe { attention_fma(hp, ewp, cep, ap, hd) };
        return;
    }
    let mut score = attention_scores::<FMA>(hp, ewp, hd);
    let mx = score.iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v));
    for sc in &mut score {
        *sc = exp_approx(*sc - mx);
    }
    let z: f32 = score.iter().sum();
    for (t, sc) in score.iter().enumerate() {
        let al = sc / z;
        for (av, cv) in ap.iter_mut().zip(&cep[t * hd..(t + 1) * hd]) {
            *av += al * cv;
        }
    }
}

/// The `OBS_LEN` attention scores `d . (W_a E_t)` of the decoder state `hp` (portable).
#[inline(always)]
fn attention_scores<const FMA: bool>(hp: &[f32], ewp: &[f32], hd: usize) -> [f32; OBS_LEN] {
    // four partial sums over j (j mod 4), so that the accumulation is not one
    // chain of 64 dependent multiply-adds
    let mut part = [[0f32; OBS_LEN]; 4];
    for (hj4, rows) in hp.chunks_exact(4).zip(ewp.chunks_exact(4 * OBS_LEN)) {
        for (q, (&hj, row)) in hj4.iter().zip(rows.chunks_exact(OBS_LEN)).enumerate() {
            for (sc, &r) in part[q].iter_mut().zip(row) {
                *sc = if FMA {
                    hj.mul_add(r, *sc)
                } else {
                    *sc + hj * r
                };
            }
        }
    }
    let done = hd - hd % 4;
    for (&hj, row) in hp[done..]
        .iter()
        .zip(ewp[done * OBS_LEN..].chunks_exact(OBS_LEN))
    {
        for (sc, &r) in part[0].iter_mut().zip(row) {
            *sc = if FMA {
                hj.mul_add(r, *sc)
            } else {
                *sc + hj * r
            };
        }
    }
    std::array::from_fn(|t| (part[0][t] + part[1][t]) + (part[2][t] + part[3][t]))
}

/// The outputs of decoder step `k` from the combination layer `a`: per pedestrian the mean
/// (`cv_m[p]`, its constant-velocity displacement per step, times `k + 1`, plus the scaled
/// offset) and the Cholesky factor into `steps[p][k]`, and the mean fed back into `prev`.
#[inline(always)]
fn emit_step(
    f: &FastWeights,
    a: &[f32],
    prev: &mut [f32; BLOCK * DEC_IN],
    k: usize,
    cv_m: &[f32; BLOCK],
    pos_scale_m: f32,
    steps: &mut [[StepOut; PRED_LEN]; BLOCK],
) {
    let (w, hd) = (&f.w, f.w.hidden);
    let mut o = [0f32; BLOCK * OUT_DIM];
    // 5 outputs: row-major dot products vectorise better than the transposed form
    for p in 0..BLOCK {
        let ap = &a[p * hd..(p + 1) * hd];
        for j in 0..OUT_DIM {
            o[p * OUT_DIM + j] = w.out_b[j] + dot(&w.out_w[j * hd..(j + 1) * hd], ap);
        }
    }
    for p in 0..BLOCK {
        let o = &o[p * OUT_DIM..(p + 1) * OUT_DIM];
        let mean = [
            cv_m[p] * (k + 1) as f32 + pos_scale_m * o[0],
            pos_scale_m * o[1],
        ];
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
