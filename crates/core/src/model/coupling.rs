//! Coupled translations of a revolute joint: `t(q) = Σₖ fₖ(q)·bₖ` in the joint frame, with each
//! `fₖ` a linear function or a cubic spline of the joint angle `q` (OpenSim's knee: the tibia
//! slides along the femur as the knee bends). The joint's motion becomes
//! `joint_T_moving(q) = [Rot(axis, q), t(q)]` (eq. C1), and its twist column gains the linear
//! velocity `t′(q)` (eq. C2); see [`crate::kinematics`].

use crate::lie::Vec3;

/// A scalar function of the joint angle with its first two derivatives.
#[derive(Clone, Debug, PartialEq)]
pub enum CouplingFunction {
    /// `f(q) = slope·q + intercept`.
    Linear { slope: f64, intercept: f64 },
    /// An interpolating cubic spline (linear beyond its knots).
    Spline(CubicSpline),
}

impl CouplingFunction {
    /// `(f(q), f′(q), f″(q))`.
    pub fn eval(&self, q: f64) -> (f64, f64, f64) {
        match self {
            CouplingFunction::Linear { slope, intercept } => (slope * q + intercept, *slope, 0.0),
            CouplingFunction::Spline(s) => s.eval(q),
        }
    }

    /// `f‴(q)` (piecewise constant for a spline, zero outside its knots).
    pub fn third(&self, q: f64) -> f64 {
        match self {
            CouplingFunction::Linear { .. } => 0.0,
            CouplingFunction::Spline(s) => s.third(q),
        }
    }

    /// This function multiplied by `k`.
    pub fn scaled(&self, k: f64) -> CouplingFunction {
        match self {
            CouplingFunction::Linear { slope, intercept } => CouplingFunction::Linear {
                slope: k * slope,
                intercept: k * intercept,
            },
            CouplingFunction::Spline(s) => CouplingFunction::Spline(s.scaled(k)),
        }
    }

    /// Smallest and largest value over `[lo, hi]` (sampled at 200 points and the knots).
    pub fn range_over(&self, lo: f64, hi: f64) -> (f64, f64) {
        let mut xs: Vec<f64> = (0..=200)
            .map(|i| lo + (hi - lo) * i as f64 / 200.0)
            .collect();
        if let CouplingFunction::Spline(s) = self {
            xs.extend(s.x.iter().copied().filter(|x| (lo..=hi).contains(x)));
        }
        xs.iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                let v = self.eval(x).0;
                (a.min(v), b.max(v))
            })
    }
}

/// A cubic spline through `(xᵢ, yᵢ)`: `s(x) = yᵢ + bᵢ·h + cᵢ·h² + dᵢ·h³`, `h = x − xᵢ` on
/// `[xᵢ, xᵢ₊₁]` (eq. C3), with the end conditions of Forsythe, Malcolm & Moler (the third
/// derivative at each end matches the cubic through the four end knots; SIMM's and OpenSim's
/// `SimmSpline`). Outside the knots: the tangent line at the end knot. Two knots: a line.
#[derive(Clone, Debug, PartialEq)]
pub struct CubicSpline {
    /// Knots, strictly increasing.
    pub x: Vec<f64>,
    /// Values at the knots.
    pub y: Vec<f64>,
    b: Vec<f64>,
    c: Vec<f64>,
    d: Vec<f64>,
}

impl CubicSpline {
    /// The spline through the knots, or a message if there are fewer than two knots, the lengths
    /// differ, a number is not finite or the knots do not increase strictly.
    pub fn new(x: Vec<f64>, y: Vec<f64>) -> Result<CubicSpline, String> {
        let n = x.len();
        if n < 2 || y.len() != n {
            return Err(format!(
                "a spline needs at least 2 knots and as many values ({} x, {} y)",
                n,
                y.len()
            ));
        }
        if x.iter().chain(&y).any(|v| !v.is_finite()) {
            return Err("a spline knot or value is not finite".into());
        }
        if x.windows(2).any(|w| w[1] <= w[0]) {
            return Err("spline knots must increase strictly".into());
        }
        let (mut b, mut c, mut d) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        if n < 3 {
            b[0] = (y[1] - y[0]) / (x[1] - x[0]);
            b[1] = b[0];
            return Ok(CubicSpline { x, y, b, c, d });
        }
        let m = n - 1;
        // Tridiagonal system for σᵢ = s″(xᵢ)/6 (FMM): d = spacing, b = diagonal, c = rhs.
        d[0] = x[1] - x[0];
        c[1] = (y[1] - y[0]) / d[0];
        for i in 1..m {
            d[i] = x[i + 1] - x[i];
            b[i] = 2.0 * (d[i - 1] + d[i]);
            c[i + 1] = (y[i + 1] - y[i]) / d[i];
            c[i] = c[i + 1] - c[i];
        }
        b[0] = -d[0];
        b[m] = -d[m - 1];
        c[0] = 0.0;
        c[m] = 0.0;
        if n > 3 {
            c[0] = c[2] / (x[3] - x[1]) - c[1] / (x[2] - x[0]);
            c[m] = c[m - 1] / (x[m] - x[m - 2]) - c[m - 2] / (x[m - 1] - x[m - 3]);
            c[0] = c[0] * d[0] * d[0] / (x[3] - x[0]);
            c[m] = -c[m] * d[m - 1] * d[m - 1] / (x[m] - x[m - 3]);
        }
        for i in 1..n {
            let t = d[i - 1] / b[i - 1];
            b[i] -= t * d[i - 1];
            c[i] -= t * c[i - 1];
        }
        c[m] /= b[m];
        for i in (0..m).rev() {
            c[i] = (c[i] - d[i] * c[i + 1]) / b[i];
        }
        b[m] = (y[m] - y[m - 1]) / d[m - 1] + d[m - 1] * (c[m - 1] + 2.0 * c[m]);
        for i in 0..m {
            b[i] = (y[i + 1] - y[i]) / d[i] - d[i] * (c[i + 1] + 2.0 * c[i]);
            d[i] = (c[i + 1] - c[i]) / d[i];
            c[i] *= 3.0;
        }
        c[m] *= 3.0;
        d[m] = d[m - 1];
        Ok(CubicSpline { x, y, b, c, d })
    }

    /// `(s(x), s′(x), s″(x))` (eq. C3; the end tangent line outside the knots).
    pub fn eval(&self, x: f64) -> (f64, f64, f64) {
        let n = self.x.len();
        if x <= self.x[0] {
            return (self.y[0] + self.b[0] * (x - self.x[0]), self.b[0], 0.0);
        }
        if x >= self.x[n - 1] {
            let m = n - 1;
            return (self.y[m] + self.b[m] * (x - self.x[m]), self.b[m], 0.0);
        }
        let i = self
            .x
            .partition_point(|&k| k <= x)
            .saturating_sub(1)
            .min(n - 2);
        let h = x - self.x[i];
        let (b, c, d) = (self.b[i], self.c[i], self.d[i]);
        (
            self.y[i] + h * (b + h * (c + h * d)),
            b + h * (2.0 * c + 3.0 * h * d),
            2.0 * c + 6.0 * h * d,
        )
    }

    /// `s‴(x)`: `6·dᵢ` inside the knots, zero outside.
    pub fn third(&self, x: f64) -> f64 {
        let n = self.x.len();
        if x <= self.x[0] || x >= self.x[n - 1] {
            return 0.0;
        }
        let i = self
            .x
            .partition_point(|&k| k <= x)
            .saturating_sub(1)
            .min(n - 2);
        6.0 * self.d[i]
    }

    /// This spline with every value multiplied by `k`.
    pub fn scaled(&self, k: f64) -> CubicSpline {
        let s = |v: &[f64]| v.iter().map(|a| a * k).collect::<Vec<f64>>();
        CubicSpline {
            x: self.x.clone(),
            y: s(&self.y),
            b: s(&self.b),
            c: s(&self.c),
            d: s(&self.d),
        }
    }
}

/// The translation of a revolute joint's moving frame as a function of its angle (eq. C1):
/// `t(q) = Σₖ fₖ(q)·bₖ`, axes `bₖ` in the joint frame.
#[derive(Clone, Debug, PartialEq)]
pub struct CoupledTranslation {
    /// `(bₖ, fₖ)`: a unit axis of the joint frame and the distance along it (m).
    pub terms: Vec<(Vec3, CouplingFunction)>,
}

impl CoupledTranslation {
    /// `(t(q), t′(q), t″(q))` in the joint frame.
    pub fn eval(&self, q: f64) -> (Vec3, Vec3, Vec3) {
        let mut out = (Vec3::zeros(), Vec3::zeros(), Vec3::zeros());
        for (axis, f) in &self.terms {
            let (v, dv, ddv) = f.eval(q);
            out.0 += axis * v;
            out.1 += axis * dv;
            out.2 += axis * ddv;
        }
        out
    }

    /// `t‴(q)` in the joint frame.
    pub fn third(&self, q: f64) -> Vec3 {
        self.terms.iter().map(|(axis, f)| axis * f.third(q)).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spline_interpolates_and_differentiates() {
        let x: Vec<f64> = (0..8).map(|i| -2.0 + 0.6 * i as f64).collect();
        let y: Vec<f64> = x.iter().map(|v| v.sin()).collect();
        let s = CubicSpline::new(x.clone(), y.clone()).unwrap();
        for (a, b) in x.iter().zip(&y) {
            assert!((s.eval(*a).0 - b).abs() < 1e-12);
        }
        // A cubic is reproduced exactly by the FMM end conditions.
        let yc: Vec<f64> = x.iter().map(|v| v * v * v - 2.0 * v + 1.0).collect();
        let sc = CubicSpline::new(x.clone(), yc).unwrap();
        for k in 0..50 {
            let v = -1.9 + 0.08 * k as f64;
            let (f, df, ddf) = sc.eval(v);
            assert!((f - (v * v * v - 2.0 * v + 1.0)).abs() < 1e-9, "{v}");
            assert!((df - (3.0 * v * v - 2.0)).abs() < 1e-8);
            assert!((ddf - 6.0 * v).abs() < 1e-7);
        }
        let h = 1e-6;
        for k in 0..40 {
            let v = -2.5 + 0.12 * k as f64;
            let fd = (s.eval(v + h).0 - s.eval(v - h).0) / (2.0 * h);
            assert!((fd - s.eval(v).1).abs() < 1e-6, "{v}");
        }
        assert!(CubicSpline::new(vec![0.0, 0.0], vec![1.0, 2.0]).is_err());
    }
}
