//! The discrete motion model of one dof (eqs. 6–8 generalised): white jerk, or for the floating
//! base's translation a mean-reverting model ([`FilterConfig::base_accel_time_constant`],
//! [`FilterConfig::base_velocity_time_constant`]).
//!
//! Per dof `(θ, ω, α)`: (M1) `θ̇ = ω`, `ω̇ = −ω/τ_v + α`, `α̇ = −α/τ_a + w`, `w` white with the
//! jerk intensity `q` (`jerk_translation`, (m/s³)²·s); `τ_v = ∞` is the Singer model (an
//! Ornstein–Uhlenbeck acceleration), `τ_v = τ_a = ∞` the white jerk of eqs. (7–8). With
//! `A = [[0, 1, 0], [0, −1/τ_v, 1], [0, 0, −1/τ_a]]` the exact discrete model is
//!
//! (M2) `F = exp(A·dt)`,
//!
//! (M3) `Q = q·∫₀^dt g(s)·g(s)ᵀ ds`, `g(s) = exp(A·s)·e₃` (the response to an impulse of `w` a
//! time `s` before the end of the step),
//!
//! evaluated as (M4) `F = Σₖ (A·h)ᵏ/k!`, `Q = q·h·Σ_{k,l} u_k·u_lᵀ/(k + l + 1)` with
//! `u_k = (A·h)ᵏ·e₃/k!`, on sub-steps `h = dt/m` with `(1 + 1/min τ)·h ≤ 1/2` (18 terms: the
//! remainder is below 1e-20 relative; the leading term of every entry is exact, so nothing
//! cancels, unlike the closed forms of Singer (1970), which lose `~(dt/τ)⁻⁴·ε` in `Q_θθ`), and
//! the exact composition `F(2h) = F(h)²`, `Q(2h) = F(h)·Q(h)·F(h)ᵀ + Q(h)`. For `τ_v = ∞`,
//! `x = dt/τ_a`: `F_θα = dt²·(x − 1 + e⁻ˣ)/x²`, `F_ωα = dt·(1 − e⁻ˣ)/x`, `F_αα = e⁻ˣ`, and `Q`
//! the closed forms of Singer (1970) (checked in the tests); for `τ_a = τ_v = ∞`, `F = [[1, dt,
//! dt²/2], [0, 1, dt], [0, 0, 1]]`, `Q = q·[[dt⁵/20, dt⁴/8, dt³/6], [·, dt³/3, dt²/2], [·, ·,
//! dt]]`. The steady-state variances: Singer `Var(α) = q·τ_a/2`; with both finite
//! `Var(ω) = q·τ_v²·τ_a²/(2(τ_v + τ_a))`.
//!
//! [`FilterConfig::base_accel_time_constant`]: super::FilterConfig::base_accel_time_constant
//! [`FilterConfig::base_velocity_time_constant`]: super::FilterConfig::base_velocity_time_constant

/// Terms of the series (M4).
const SERIES_TERMS: usize = 18;

/// The discrete model of one dof over one step (eqs. M2–M3), per unit jerk intensity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Discrete {
    /// `F` of eq. (M2) (upper triangular, `F_θθ = 1`).
    pub f: nalgebra::Matrix3<f64>,
    /// `Q / q` as `[θθ, θω, θα, ωω, ωα, αα]`.
    pub q: [f64; 6],
}

/// The model of eqs. (M2–M3) for a step `dt > 0`, velocity time constant `tau_v > 0` and
/// acceleration time constant `tau_a > 0` (`∞`: no mean reversion; both `∞`: white jerk), by
/// the series (M4) on sub-steps of `dt/m` with `(1 + 1/τ)·dt/m ≤ 1/2` and the exact
/// composition `F(dt) = F(dt/m)ᵐ`, `Q(dt) = Σⱼ F(j·dt/m)·Q(dt/m)·F(j·dt/m)ᵀ`.
pub(super) fn discrete(dt: f64, tau_v: f64, tau_a: f64) -> Discrete {
    let (bv, ba) = (1.0 / tau_v, 1.0 / tau_a);
    let norm = 1.0 + bv.max(ba);
    let m = ((2.0 * norm * dt).ceil() as usize).max(1);
    let h = dt / m as f64;
    let a = nalgebra::Matrix3::new(0.0, 1.0, 0.0, 0.0, -bv, 1.0, 0.0, 0.0, -ba);
    // u_k = (A·h)ᵏ·e₃/k!, F(h) = Σ (A·h)ᵏ/k!, Q(h) = h·Σ_{k,l} u_k·u_lᵀ/(k + l + 1).
    let ah = a * h;
    let mut f = nalgebra::Matrix3::identity();
    let mut term = nalgebra::Matrix3::identity();
    let mut u = [nalgebra::Vector3::zeros(); SERIES_TERMS];
    u[0] = nalgebra::Vector3::z();
    for k in 1..SERIES_TERMS {
        term = term * ah / k as f64;
        f += term;
        u[k] = ah * u[k - 1] / k as f64;
    }
    let mut q = nalgebra::Matrix3::zeros();
    for (k, uk) in u.iter().enumerate() {
        for (l, ul) in u.iter().enumerate() {
            q += uk * ul.transpose() * (h / (k + l + 1) as f64);
        }
    }
    // Compose the m sub-steps: (F, Q) ← (F_h·F, F_h·Q·F_hᵀ + Q_h).
    let (fh, qh) = (f, q);
    for _ in 1..m {
        q = fh * q * fh.transpose() + qh;
        f = fh * f;
    }
    let q = 0.5 * (q + q.transpose());
    Discrete {
        f,
        q: [
            q[(0, 0)],
            q[(0, 1)],
            q[(0, 2)],
            q[(1, 1)],
            q[(1, 2)],
            q[(2, 2)],
        ],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Terms of the oracle series of Singer's model below.
    const ORACLE_TERMS: usize = 30;
    /// Largest `x` the oracle evaluates by its series.
    const SERIES_MAX_X: f64 = 1.0;

    /// `1/k!` for `k < ORACLE_TERMS + 3`.
    const INV_FACTORIAL: [f64; ORACLE_TERMS + 3] = {
        let mut t = [1.0; ORACLE_TERMS + 3];
        let mut k = 1;
        while k < t.len() {
            t[k] = t[k - 1] / k as f64;
            k += 1;
        }
        t
    };

    /// `1/k!` (`k ≤ ORACLE_TERMS + 2`).
    fn inv_factorial(k: usize) -> f64 {
        INV_FACTORIAL[k]
    }

    /// `ψ_a(x) = Σₙ (−x)ⁿ/(n + a)!`.
    fn series_psi(a: usize, x: f64) -> f64 {
        let mut sum = 0.0;
        let mut power = 1.0;
        for n in 0..ORACLE_TERMS {
            sum += power * inv_factorial(n + a);
            power *= -x;
            if power.abs() < 1e-20 {
                break; // the rest is below 1e-20 relative (terms ≤ |x|ⁿ)
            }
        }
        sum
    }

    /// `S_ab(x)` by the series (M4).
    fn series(a: usize, b: usize, x: f64) -> f64 {
        let mut sum = 0.0;
        let mut power = 1.0;
        for n in 0..ORACLE_TERMS {
            let c: f64 = (0..=n)
                .map(|m| inv_factorial(m + a) * inv_factorial(n - m + b))
                .sum();
            sum += c * power / (a + b + n + 1) as f64;
            power *= -x;
            if power.abs() < 1e-20 {
                break; // cₙ ≤ 2ⁿ/n! ≤ 2 and S_ab(x ≤ 1) ≥ 0.01: the rest is below 1e-17 relative
            }
        }
        sum
    }

    /// `S_ab(x)` by the closed forms (Singer 1970), `a ≥ b`; accurate for `x ≳ 1`.
    fn closed(a: usize, b: usize, x: f64) -> f64 {
        let (e, e2) = ((-x).exp(), (-2.0 * x).exp());
        match (a.max(b), a.min(b)) {
            (0, 0) => (1.0 - e2) / (2.0 * x),
            (1, 0) => (1.0 - e).powi(2) / (2.0 * x * x),
            (1, 1) => (x - 2.0 * (1.0 - e) + 0.5 * (1.0 - e2)) / x.powi(3),
            (2, 0) => (1.0 - e2 - 2.0 * x * e) / (2.0 * x.powi(3)),
            (2, 1) => (1.0 - 2.0 * x + x * x + e2 - 2.0 * e + 2.0 * x * e) / (2.0 * x.powi(4)),
            (2, 2) => {
                (1.0 - e2 + 2.0 * x - 2.0 * x * x + 2.0 * x.powi(3) / 3.0 - 4.0 * x * e)
                    / (2.0 * x.powi(5))
            }
            _ => unreachable!("orders 0–2"),
        }
    }

    /// `S_ab(x)` of Singer's model (`τ_v = ∞`), `Q_ab = q·dt^(a+b+1)·S_ab(dt/τ_a)` with `a, b`
    /// the orders 2, 1, 0 of θ, ω, α.
    fn singer_s(a: usize, b: usize, x: f64) -> f64 {
        if x <= SERIES_MAX_X {
            series(a, b, x)
        } else {
            closed(a, b, x)
        }
    }

    /// `Q/q` by composite Gauss–Legendre quadrature of (M3) (64 panels × 5 nodes), `g(s)` and
    /// `F` by nalgebra's matrix exponential.
    fn quadrature(dt: f64, tau_v: f64, tau_a: f64) -> [f64; 6] {
        let a = nalgebra::Matrix3::new(
            0.0,
            1.0,
            0.0,
            0.0,
            -1.0 / tau_v,
            1.0,
            0.0,
            0.0,
            -1.0 / tau_a,
        );
        let nodes = [
            (0.0, 128.0 / 225.0),
            (-0.538_469_310_105_683_1, 0.478_628_670_499_366_5),
            (0.538_469_310_105_683_1, 0.478_628_670_499_366_5),
            (-0.906_179_845_938_664, 0.236_926_885_056_189_1),
            (0.906_179_845_938_664, 0.236_926_885_056_189_1),
        ];
        let panels = 64;
        let h = dt / panels as f64;
        let mut q = [0.0; 6];
        for k in 0..panels {
            for (z, w) in nodes {
                let s = h * (k as f64 + 0.5 + 0.5 * z);
                let g = (a * s).exp().column(2).into_owned();
                let pairs = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)];
                for (qi, (i, j)) in q.iter_mut().zip(pairs) {
                    *qi += 0.5 * h * w * g[i] * g[j];
                }
            }
        }
        q
    }

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs().max(1e-300)
    }

    #[test]
    fn the_oracle_series_and_closed_forms_agree_where_both_are_accurate() {
        for x in [0.5, 0.8, 1.0, 1.3] {
            for (a, b) in [(0, 0), (1, 0), (1, 1), (2, 0), (2, 1), (2, 2)] {
                let (s, c) = (series(a, b, x), closed(a, b, x));
                assert!(close(s, c, 1e-12), "S_{a}{b}({x}): {s} vs {c}");
            }
            let e = (-x).exp();
            assert!((series_psi(1, x) - (1.0 - e) / x).abs() < 1e-15);
            assert!((series_psi(2, x) - (x - 1.0 + e) / (x * x)).abs() < 1e-15);
        }
    }

    /// `τ_v = ∞` is Singer's model: his closed forms (series below x = 1), x from 1e-4 to 20.
    #[test]
    fn an_infinite_velocity_time_constant_is_the_singer_model() {
        for (dt, tau) in [
            (0.01, 100.0),
            (1.0 / 120.0, 1.0),
            (0.025, 0.3),
            (0.1, 0.05),
            (1.0, 0.05),
        ] {
            let d = discrete(dt, f64::INFINITY, tau);
            let x = dt / tau;
            let f = [
                (d.f[(0, 1)], dt),
                (d.f[(0, 2)], dt * dt * series_psi_or_closed(2, x)),
                (d.f[(1, 1)], 1.0),
                (d.f[(1, 2)], dt * series_psi_or_closed(1, x)),
                (d.f[(2, 2)], (-x).exp()),
            ];
            for (k, (a, b)) in f.iter().enumerate() {
                assert!(close(*a, *b, 1e-12), "dt {dt} τ {tau} F[{k}]: {a} vs {b}");
            }
            let s = [(2, 2), (2, 1), (2, 0), (1, 1), (1, 0), (0, 0)];
            for (k, (a, b)) in s.iter().enumerate() {
                let want = dt.powi((a + b + 1) as i32) * singer_s(*a, *b, x);
                assert!(
                    close(d.q[k], want, 1e-11),
                    "dt {dt} τ {tau} Q[{k}]: {} vs {want}",
                    d.q[k]
                );
            }
        }
    }

    fn series_psi_or_closed(a: usize, x: f64) -> f64 {
        let e = (-x).exp();
        match (x <= SERIES_MAX_X, a) {
            (true, _) => series_psi(a, x),
            (false, 1) => (1.0 - e) / x,
            _ => (x - 1.0 + e) / (x * x),
        }
    }

    #[test]
    fn the_model_is_the_exponential_and_the_integral_of_eqs_m2_m3() {
        let cases = [
            (0.01, 5.0, 1.0),
            (1.0 / 120.0, 2.0, 0.3),
            (0.025, 0.5, 5.0),
            (0.5, 0.3, 0.2),
            (1.0, 1.0, 0.1),
        ];
        for (dt, tv, ta) in cases {
            let d = discrete(dt, tv, ta);
            let a = nalgebra::Matrix3::new(0.0, 1.0, 0.0, 0.0, -1.0 / tv, 1.0, 0.0, 0.0, -1.0 / ta);
            let f = (a * dt).exp();
            assert!(
                (d.f - f).amax() <= 1e-13 * f.amax(),
                "dt {dt}: {} vs {f}",
                d.f
            );
            let q = quadrature(dt, tv, ta);
            for (x, y) in d.q.iter().zip(q) {
                assert!(close(*x, y, 1e-11), "dt {dt} τ {tv} {ta}: {x} vs {y}");
            }
            // PSD: a Gram matrix.
            let m = nalgebra::Matrix3::new(
                d.q[0], d.q[1], d.q[2], d.q[1], d.q[3], d.q[4], d.q[2], d.q[4], d.q[5],
            );
            assert!(m.cholesky().is_some(), "dt {dt}");
        }
    }

    #[test]
    fn infinite_time_constants_are_the_white_jerk_model() {
        let dt: f64 = 0.01;
        let d = discrete(dt, f64::INFINITY, f64::INFINITY);
        let f = nalgebra::Matrix3::new(1.0, dt, dt * dt / 2.0, 0.0, 1.0, dt, 0.0, 0.0, 1.0);
        assert!((d.f - f).amax() < 1e-18, "{}", d.f);
        let white = [
            dt.powi(5) / 20.0,
            dt.powi(4) / 8.0,
            dt.powi(3) / 6.0,
            dt.powi(3) / 3.0,
            dt * dt / 2.0,
            dt,
        ];
        for (a, b) in d.q.iter().zip(white) {
            assert!(close(*a, b, 1e-14), "{a} vs {b}");
        }
    }

    /// The steady state of (M1) under `F`, `Q` is the continuous one: Singer `Var(α) = q·τ_a/2`;
    /// with both time constants `Var(ω) = q·τ_v²·τ_a²/(2(τ_v + τ_a))`.
    #[test]
    fn the_stationary_variances_are_the_continuous_ones() {
        let (dt, tv, ta) = (0.01, 2.0, 0.7);
        let d = discrete(dt, f64::INFINITY, ta);
        let var = d.q[5] / (1.0 - d.f[(2, 2)].powi(2));
        assert!(close(var, ta / 2.0, 1e-12), "{var}");
        // Iterate P ← F·P·Fᵀ + Q on the (ω, α) block to its fixed point.
        let d = discrete(dt, tv, ta);
        let f = d.f.fixed_view::<2, 2>(1, 1).into_owned();
        let q = nalgebra::Matrix2::new(d.q[3], d.q[4], d.q[4], d.q[5]);
        let mut p = nalgebra::Matrix2::zeros();
        for _ in 0..20_000 {
            p = f * p * f.transpose() + q;
        }
        let want = tv * tv * ta * ta / (2.0 * (tv + ta));
        assert!(close(p[(0, 0)], want, 1e-9), "{} vs {want}", p[(0, 0)]);
        assert!(close(p[(1, 1)], ta / 2.0, 1e-9), "{}", p[(1, 1)]);
    }
}
