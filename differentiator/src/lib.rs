//! Sliding-mode derivative estimators, discretized at the control rate.
//!
//! Two differentiators share one interface, [`Differentiator`]: feed it one sample per control
//! period, get the estimates of the first `N` time derivatives back.
//!
//! - [`SmfCascade`]: the paper's sliding-mode filter (55), `ζ̇ₑ = v = −ρ sign(ζₑ − ζ)`, with the
//!   continuous approximation `sign(s) ≈ tanh(K s)` of (59) (the exact sign is an option), chained
//!   as in (57)-(58): filter `i+1` is fed the derivative estimate of filter `i`.
//! - [`Levant`]: Levant's arbitrary-order robust exact differentiator (HOSM, Levant 2003), in its
//!   recursive form, which converges in finite time to the exact derivatives of a signal whose
//!   `(N+1)`-th derivative is bounded by `L`, and degrades as `ε^((N+1−i)/(N+1))` with noise `ε`.
//!
//! # Discretization
//! Both are integrated at the control rate with an explicit scheme, so a run is deterministic and
//! independent of any ODE solver:
//! - SMF: forward Euler, `ζₑ[k+1] = ζₑ[k] + T·v[k]`, and the estimate published at tick `k` is
//!   `v[k]`, computed from the sample of tick `k`. With `ρK = 800 s⁻¹` at `T = 1 ms` the linearized
//!   step factor is `1 − ρKT = 0.2`: stable and not oscillating. Stability needs `ρKT < 2`.
//! - Levant: forward Euler plus the Taylor terms of the higher states (Livne & Levant 2014, "Proper
//!   discretization of homogeneous differentiators"): `zᵢ[k+1] = zᵢ + T·vᵢ + Σⱼ₌₂^{N−i} Tʲ/j!·z_{i+j}`,
//!   which keeps the asymptotic accuracy of the continuous differentiator.
//!
//! ```
//! use differentiator::{Differentiator, SmfCascade, SmfParams};
//! let mut d = SmfCascade::<1>::new(SmfParams::default());
//! let dt_s = 1e-3;
//! let mut rate = [0.0];
//! for k in 0..2000 {
//!     rate = d.update(2.0 * (k as f64 * dt_s), dt_s); // a ramp of slope 2
//! }
//! assert!((rate[0] - 2.0).abs() < 1e-9);
//! ```
#![warn(missing_docs)]

use serde::{Deserialize, Serialize};

/// A differentiator of order `N`: one sample in, `N` derivative estimates out.
pub trait Differentiator<const N: usize> {
    /// Takes the sample of this tick and returns the estimates of the 1st..N-th derivatives.
    fn update(&mut self, sample: f64, dt_s: f64) -> [f64; N];
    /// Returns to the cold state (all filter states zero), as after a reboot.
    fn reset(&mut self);
}

/// How the switching function `sign(s)` is evaluated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Switching {
    /// `tanh(K s)`, the paper's chattering-free approximation (59).
    #[default]
    Tanh,
    /// The exact, discontinuous `sign(s)` of (55); chatters with amplitude `ρT`.
    Sign,
}

impl Switching {
    /// Evaluates the switching function for the sliding variable `s` with boundary-layer gain `k`.
    #[inline]
    pub fn eval(self, k: f64, s: f64) -> f64 {
        match self {
            Switching::Tanh => (k * s).tanh(),
            Switching::Sign => {
                if s > 0.0 {
                    1.0
                } else if s < 0.0 {
                    -1.0
                } else {
                    0.0
                }
            }
        }
    }
}

/// Gains of one sliding-mode filter (55), (59).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SmfParams {
    /// `ρ_ζ`, the largest rate the filter can follow, in signal units per second. Condition (56):
    /// `ρ_ζ > max|ζ̇|`. Default 40 (Section 4).
    pub rho: f64,
    /// `K`, the boundary-layer gain of `tanh(K s)`, in 1/signal units. Default 20 (Section 4).
    pub k: f64,
    /// The switching function. Default `tanh`.
    pub switching: Switching,
}

impl Default for SmfParams {
    fn default() -> Self {
        Self { rho: 40.0, k: 20.0, switching: Switching::Tanh }
    }
}

/// Why a set of differentiator gains is refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ParamsError {
    /// A gain that must be positive and finite is not.
    #[error("`{field}` must be positive and finite, got {value}")]
    NotPositive {
        /// The offending field.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// The Levant differentiator supports orders 1..=5 (the tabulated λ).
    #[error("Levant differentiator order {0} is outside 1..=5")]
    Order(usize),
}

fn positive(field: &'static str, value: f64) -> Result<(), ParamsError> {
    if value.is_finite() && value > 0.0 { Ok(()) } else { Err(ParamsError::NotPositive { field, value }) }
}

impl SmfParams {
    /// Checks that ρ and K are positive and finite.
    pub fn validate(&self) -> Result<(), ParamsError> {
        positive("rho", self.rho)?;
        positive("k", self.k)
    }
}

/// One sliding-mode filter (55): state `ζₑ`, output `v ≈ ζ̇`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Smf {
    /// `ζₑ`, the filter's estimate of its input.
    pub estimate: f64,
}

impl Smf {
    /// One forward-Euler step; returns `v[k]`, the derivative estimate at this tick.
    #[inline]
    pub fn update(&mut self, params: &SmfParams, input: f64, dt_s: f64) -> f64 {
        // (55) with (59): v = −ρ tanh(K (ζₑ − ζ)).
        let rate = -params.rho * params.switching.eval(params.k, self.estimate - input);
        self.estimate += dt_s * rate;
        rate
    }
}

/// `N` sliding-mode filters in series (57)-(58): filter `i+1` differentiates filter `i`'s output.
#[derive(Clone, Debug, PartialEq)]
pub struct SmfCascade<const N: usize> {
    params: SmfParams,
    filters: [Smf; N],
}

impl<const N: usize> SmfCascade<N> {
    /// A cold cascade (every `ζₑ = 0`, as in the paper).
    pub fn new(params: SmfParams) -> Self {
        Self { params, filters: [Smf::default(); N] }
    }

    /// The gains in use.
    pub fn params(&self) -> &SmfParams {
        &self.params
    }
}

impl<const N: usize> Differentiator<N> for SmfCascade<N> {
    fn update(&mut self, sample: f64, dt_s: f64) -> [f64; N] {
        let mut out = [0.0; N];
        let mut input = sample;
        for (filter, estimate) in self.filters.iter_mut().zip(out.iter_mut()) {
            input = filter.update(&self.params, input, dt_s);
            *estimate = input;
        }
        out
    }

    fn reset(&mut self) {
        self.filters = [Smf::default(); N];
    }
}

/// Levant's tabulated gains λ₀..λ₅ (Levant 2003), valid for differentiators up to order 5.
pub const LEVANT_LAMBDA: [f64; 6] = [1.1, 1.5, 2.0, 3.0, 5.0, 8.0];

/// Parameters of the Levant differentiator.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LevantParams {
    /// `L`, the bound on `|f^(N+1)|` of the differentiated signal, in signal units per s^(N+1).
    /// Larger follows faster signals, at the price of more noise. Default 30.
    pub lipschitz: f64,
}

impl Default for LevantParams {
    fn default() -> Self {
        Self { lipschitz: 30.0 }
    }
}

impl LevantParams {
    /// Checks that `L` is positive and finite.
    pub fn validate(&self) -> Result<(), ParamsError> {
        positive("lipschitz", self.lipschitz)
    }
}

/// Levant's robust exact differentiator of order `N` in recursive form:
/// `v₀ = −λ_N L^{1/(N+1)} |z₀ − f|^{N/(N+1)} sign(z₀ − f) + z₁`,
/// `vᵢ = −λ_{N−i} L^{1/(N+1−i)} |zᵢ − v_{i−1}|^{(N−i)/(N+1−i)} sign(zᵢ − v_{i−1}) + z_{i+1}`,
/// `v_N = −λ₀ L sign(z_N − v_{N−1})`, `żᵢ = vᵢ`; `zᵢ` estimates `f⁽ⁱ⁾`.
#[derive(Clone, Debug, PartialEq)]
pub struct Levant<const N: usize> {
    params: LevantParams,
    /// `z₀`, the estimate of the signal itself.
    value: f64,
    /// `z₁..z_N`, the derivative estimates.
    derivatives: [f64; N],
    /// Whether `z₀` has been set from the first sample.
    primed: bool,
    /// `λ_{N−i} L^{1/(N+1−i)}` for `i = 0..=N`, precomputed so the step has no `powf` of `L`.
    gain: [f64; 6],
}

impl<const N: usize> Levant<N> {
    /// A cold differentiator. `z₀` is set to the first sample it sees (the derivative states
    /// start at zero), which avoids a needless transient of `|z₀ − f|^{N/(N+1)}` from zero.
    pub fn new(params: LevantParams) -> Result<Self, ParamsError> {
        params.validate()?;
        if N == 0 || N > 5 {
            return Err(ParamsError::Order(N));
        }
        let mut gain = [0.0; 6];
        for (i, g) in gain.iter_mut().enumerate().take(N + 1) {
            let order_left = (N + 1 - i) as f64;
            *g = LEVANT_LAMBDA[N - i] * params.lipschitz.powf(1.0 / order_left);
        }
        Ok(Self { params, value: 0.0, derivatives: [0.0; N], primed: false, gain })
    }

    /// The parameters in use.
    pub fn params(&self) -> &LevantParams {
        &self.params
    }
}

#[inline]
fn signed_power(x: f64, exponent: f64) -> f64 {
    if exponent == 0.0 { Switching::Sign.eval(1.0, x) } else { x.abs().powf(exponent).copysign(x) }
}

impl<const N: usize> Differentiator<N> for Levant<N> {
    fn update(&mut self, sample: f64, dt_s: f64) -> [f64; N] {
        if !self.primed {
            self.value = sample;
            self.primed = true;
        }
        // z = [z₀, z₁, …, z_N] and the velocities v of the recursive form.
        let mut z = [0.0; 6];
        z[0] = self.value;
        z[1..=N].copy_from_slice(&self.derivatives);
        let mut v = [0.0; 6];
        let mut target = sample;
        for i in 0..=N {
            let order_left = (N + 1 - i) as f64;
            let exponent = (order_left - 1.0) / order_left;
            let next = if i < N { z[i + 1] } else { 0.0 };
            v[i] = -self.gain[i] * signed_power(z[i] - target, exponent) + next;
            target = v[i];
        }
        // Euler plus the Taylor terms of the higher states (Livne & Levant 2014).
        let mut z_next = [0.0; 6];
        for i in 0..=N {
            let mut taylor = 0.0;
            let mut coeff = dt_s; // T^j / j!, starting from j = 1
            for j in 2..=(N - i) {
                coeff *= dt_s / j as f64;
                taylor += coeff * z[i + j];
            }
            z_next[i] = z[i] + dt_s * v[i] + taylor;
        }
        self.value = z_next[0];
        self.derivatives.copy_from_slice(&z_next[1..=N]);
        // Published estimates are those of this tick, consistent with the SMF's v[k].
        let mut out = [0.0; N];
        out.copy_from_slice(&z[1..=N]);
        out
    }

    fn reset(&mut self) {
        self.value = 0.0;
        self.derivatives = [0.0; N];
        self.primed = false;
    }
}

/// Which differentiator to use, with its gains; what a scenario selects.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum DifferentiatorConfig {
    /// The paper's cascade of sliding-mode filters.
    Smf(SmfParams),
    /// Levant's robust exact differentiator.
    Levant(LevantParams),
}

impl Default for DifferentiatorConfig {
    fn default() -> Self {
        DifferentiatorConfig::Smf(SmfParams::default())
    }
}

impl DifferentiatorConfig {
    /// Checks the gains.
    pub fn validate(&self) -> Result<(), ParamsError> {
        match self {
            DifferentiatorConfig::Smf(p) => p.validate(),
            DifferentiatorConfig::Levant(p) => p.validate(),
        }
    }

    /// Builds a cold differentiator of order `N`.
    pub fn build<const N: usize>(&self) -> Result<AnyDifferentiator<N>, ParamsError> {
        self.validate()?;
        Ok(match self {
            DifferentiatorConfig::Smf(p) => AnyDifferentiator::Smf(SmfCascade::new(*p)),
            DifferentiatorConfig::Levant(p) => AnyDifferentiator::Levant(Levant::new(*p)?),
        })
    }
}

/// Either differentiator, dispatched without a heap allocation.
#[derive(Clone, Debug, PartialEq)]
pub enum AnyDifferentiator<const N: usize> {
    /// See [`SmfCascade`].
    Smf(SmfCascade<N>),
    /// See [`Levant`].
    Levant(Levant<N>),
}

impl<const N: usize> Differentiator<N> for AnyDifferentiator<N> {
    #[inline]
    fn update(&mut self, sample: f64, dt_s: f64) -> [f64; N] {
        match self {
            AnyDifferentiator::Smf(d) => d.update(sample, dt_s),
            AnyDifferentiator::Levant(d) => d.update(sample, dt_s),
        }
    }

    fn reset(&mut self) {
        match self {
            AnyDifferentiator::Smf(d) => d.reset(),
            AnyDifferentiator::Levant(d) => d.reset(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT_S: f64 = 1e-3;

    /// Max abs error of each derivative estimate over `[t_settle, t_end]` for a signal `f` with
    /// known derivatives `df(t)[i] = f^(i+1)(t)`; `noise(k)` is added to each sample.
    fn worst_error<const N: usize>(
        d: &mut impl Differentiator<N>,
        f: impl Fn(f64) -> f64,
        df: impl Fn(f64) -> [f64; N],
        noise: impl Fn(usize) -> f64,
        t_settle: f64,
        t_end: f64,
    ) -> [f64; N] {
        let mut worst = [0.0f64; N];
        let ticks = (t_end / DT_S) as usize;
        for k in 0..ticks {
            let t = k as f64 * DT_S;
            let est = d.update(f(t) + noise(k), DT_S);
            if t >= t_settle {
                let truth = df(t);
                for i in 0..N {
                    worst[i] = worst[i].max((est[i] - truth[i]).abs());
                }
            }
        }
        worst
    }

    /// A deterministic pseudo-random sequence in [-1, 1] (a 64-bit LCG), enough for a noise test.
    fn uniform_noise(amplitude: f64) -> impl Fn(usize) -> f64 {
        move |k| {
            let x = (k as u64 + 1).wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let unit = (x >> 11) as f64 / (1u64 << 53) as f64;
            amplitude * (2.0 * unit - 1.0)
        }
    }

    fn sine(t: f64) -> f64 {
        (2.0 * t).sin()
    }
    fn sine_derivatives(t: f64) -> [f64; 3] {
        [2.0 * (2.0 * t).cos(), -4.0 * (2.0 * t).sin(), -8.0 * (2.0 * t).cos()]
    }

    #[test]
    fn smf_tracks_a_ramp_exactly_after_transient() {
        // For a ramp the tanh filter settles to a constant lag and v equals the slope exactly.
        let mut d = SmfCascade::<2>::new(SmfParams::default());
        let w = worst_error(&mut d, |t| 3.0 * t, |_| [3.0, 0.0], |_| 0.0, 2.0, 4.0);
        assert!(w[0] < 1e-9 && w[1] < 1e-8, "{w:?}");
    }

    #[test]
    fn smf_cascade_recovers_sine_derivatives() {
        // The linearized filter is a first-order lag of time constant 1/(ρK) = 1.25 ms, so the
        // i-th derivative of sin(ωt) lags by about i·ω/(ρK) rad: bounds of 2·i·ω^(i+1)/(ρK).
        let mut d = SmfCascade::<3>::new(SmfParams::default());
        let w = worst_error(&mut d, sine, sine_derivatives, |_| 0.0, 3.0, 10.0);
        let rho_k = 800.0;
        assert!(w[0] < 2.0 * 4.0 / rho_k, "{w:?}");
        assert!(w[1] < 2.0 * 2.0 * 8.0 / rho_k, "{w:?}");
        assert!(w[2] < 2.0 * 3.0 * 16.0 / rho_k, "{w:?}");
    }

    #[test]
    fn smf_recovers_polynomial_derivatives() {
        // f = 0.5 t³ − t: f' = 1.5 t² − 1 stays below ρ = 40 on [0, 4].
        let mut d = SmfCascade::<2>::new(SmfParams::default());
        let w = worst_error(&mut d, |t| 0.5 * t * t * t - t, |t| [1.5 * t * t - 1.0, 3.0 * t], |_| 0.0, 1.0, 4.0);
        assert!(w[0] < 0.02 && w[1] < 0.05, "{w:?}");
    }

    #[test]
    fn smf_exact_sign_chatters_with_amplitude_rho_dt() {
        let params = SmfParams { switching: Switching::Sign, ..SmfParams::default() };
        let mut f = Smf::default();
        // Constant input: the estimate chatters around it within ρT and v is ±ρ.
        let mut worst = 0.0f64;
        for k in 0..1000 {
            let v = f.update(&params, 0.3, DT_S);
            if k > 100 {
                worst = worst.max((f.estimate - 0.3).abs());
                assert!(v.abs() <= params.rho);
            }
        }
        assert!(worst <= params.rho * DT_S + 1e-12, "{worst}");
    }

    #[test]
    fn smf_degrades_gracefully_with_noise() {
        // Noise of amplitude ε passes to the first derivative at most as ρ·tanh(K·2ε) (below the
        // 2ε/T of a finite difference), and the error shrinks in proportion when ε does.
        let run = |eps: f64| {
            let mut d = SmfCascade::<1>::new(SmfParams::default());
            worst_error(&mut d, sine, |t| [sine_derivatives(t)[0]], uniform_noise(eps), 3.0, 10.0)[0]
        };
        let eps = 1e-3;
        let (coarse, fine) = (run(eps), run(eps / 10.0));
        assert!(coarse < 40.0 * (20.0 * 2.0 * eps).tanh() + 0.02, "{coarse}");
        assert!(coarse < 2.0 * eps / DT_S, "{coarse}");
        assert!(fine < coarse / 5.0, "{fine} vs {coarse}");
    }

    #[test]
    fn levant_recovers_sine_derivatives() {
        // |f⁽⁴⁾| = 16 ≤ L = 30.
        let mut d = Levant::<3>::new(LevantParams { lipschitz: 30.0 }).expect("valid");
        let w = worst_error(&mut d, sine, sine_derivatives, |_| 0.0, 3.0, 10.0);
        assert!(w[0] < 1e-3 && w[1] < 2e-2 && w[2] < 0.3, "{w:?}");
    }

    #[test]
    fn levant_recovers_polynomial_derivatives_exactly() {
        // A cubic has f⁽⁴⁾ = 0: after finite-time convergence the discrete differentiator is
        // exact up to its homogeneous discretization bound |zᵢ − f⁽ⁱ⁾| ≤ μ L T^(N+1−i).
        let lipschitz = 5.0;
        let mut d = Levant::<3>::new(LevantParams { lipschitz }).expect("valid");
        let w = worst_error(
            &mut d,
            |t| 0.2 * t * t * t - t * t + 0.5,
            |t| [0.6 * t * t - 2.0 * t, 1.2 * t - 2.0, 1.2],
            |_| 0.0,
            6.0,
            10.0,
        );
        for (i, err) in w.iter().enumerate() {
            let bound = 20.0 * lipschitz * DT_S.powi(3 - i as i32);
            assert!(*err < bound, "derivative {}: {err} >= {bound}", i + 1);
        }
    }

    #[test]
    fn levant_degrades_gracefully_with_noise() {
        // Accuracy of the i-th derivative scales as L^{i/(N+1)} ε^{(N+1−i)/(N+1)}.
        let eps = 1e-4;
        let mut d = Levant::<1>::new(LevantParams { lipschitz: 10.0 }).expect("valid");
        let w = worst_error(&mut d, sine, |t| [sine_derivatives(t)[0]], uniform_noise(eps), 3.0, 10.0);
        let scale = 10.0f64.powf(0.5) * eps.powf(0.5);
        assert!(w[0] < 10.0 * scale, "{w:?} vs {scale}");
    }

    #[test]
    fn differentiators_are_deterministic_and_reset_to_cold() {
        for config in
            [DifferentiatorConfig::Smf(SmfParams::default()), DifferentiatorConfig::Levant(LevantParams::default())]
        {
            let mut a = config.build::<3>().expect("valid");
            let mut b = config.build::<3>().expect("valid");
            let run = |d: &mut AnyDifferentiator<3>| -> Vec<u64> {
                (0..500).flat_map(|k| d.update(sine(k as f64 * DT_S), DT_S)).map(f64::to_bits).collect()
            };
            let first = run(&mut a);
            assert_eq!(first, run(&mut b));
            a.reset();
            assert_eq!(first, run(&mut a));
        }
    }

    #[test]
    fn bad_gains_are_refused() {
        let bad = DifferentiatorConfig::Smf(SmfParams { rho: -1.0, ..SmfParams::default() });
        assert_eq!(bad.validate(), Err(ParamsError::NotPositive { field: "rho", value: -1.0 }));
        assert!(Levant::<6>::new(LevantParams::default()).is_err());
        assert!(Levant::<2>::new(LevantParams { lipschitz: f64::NAN }).is_err());
    }
}
