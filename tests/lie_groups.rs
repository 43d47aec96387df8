//! Property and Jacobian tests for `lgekf_core::lie`: SO(2), SO(3), SE(3), Rⁿ and the product group.
//!
//! Every analytic Jacobian is compared with a central-difference Jacobian taken on the group
//! (inputs perturbed as `X·Exp(±h·eᵢ)`, outputs differenced as `f(X⊕hεᵢ) ⊖ f(X⊕−hεᵢ)`), by one
//! generic helper [`fd_jacobian`], at the identity, at angles ~1e-8, within 1e-6 of π and at
//! random states. The group checks themselves are written once in [`check_group`].

use std::f64::consts::PI;
use std::fmt::Debug;

use lgekf_core::lie::product::{self, ProductGroup};
use lgekf_core::lie::{
    rn, se3, so2, so3, Element, FactorKind, Mat3, Mat6, Vec3, Vec6, SE3, SO2, SO3,
};
use nalgebra::{DMatrix, DVector, Matrix4, Vector2};
use proptest::prelude::*;

// ---------------------------------------------------------------------------------------------
// Generic manifold / group interface used by the checks
// ---------------------------------------------------------------------------------------------

/// A manifold with right plus and right minus, as seen by the finite-difference helper.
trait Manifold: Clone + Debug {
    /// Tangent dimension.
    fn dim(&self) -> usize;
    /// `self ⊕ d`.
    fn plus(&self, d: &DVector<f64>) -> Self;
    /// `self ⊖ other`.
    fn minus(&self, other: &Self) -> DVector<f64>;
}

impl Manifold for DVector<f64> {
    fn dim(&self) -> usize {
        self.len()
    }
    fn plus(&self, d: &DVector<f64>) -> Self {
        self + d
    }
    fn minus(&self, other: &Self) -> DVector<f64> {
        self - other
    }
}

impl Manifold for Vec3 {
    fn dim(&self) -> usize {
        3
    }
    fn plus(&self, d: &DVector<f64>) -> Self {
        self + Vec3::new(d[0], d[1], d[2])
    }
    fn minus(&self, other: &Self) -> DVector<f64> {
        DVector::from_column_slice((self - other).as_slice())
    }
}

impl Manifold for Vector2<f64> {
    fn dim(&self) -> usize {
        2
    }
    fn plus(&self, d: &DVector<f64>) -> Self {
        self + Vector2::new(d[0], d[1])
    }
    fn minus(&self, other: &Self) -> DVector<f64> {
        DVector::from_column_slice((self - other).as_slice())
    }
}

/// The operations of one Lie group, wrapped so the checks are written once for all groups.
trait Group: Manifold + Copy {
    /// The space the group acts on.
    type Point: Manifold;
    const NAME: &'static str;
    const DIM: usize;
    fn identity() -> Self;
    fn compose(&self, o: &Self) -> Self;
    fn inverse(&self) -> Self;
    fn exp(t: &DVector<f64>) -> Self;
    fn log(&self) -> DVector<f64>;
    fn adj(&self) -> DMatrix<f64>;
    fn rjac(t: &DVector<f64>) -> DMatrix<f64>;
    fn rjacinv(t: &DVector<f64>) -> DMatrix<f64>;
    fn ljac(t: &DVector<f64>) -> DMatrix<f64>;
    fn ljacinv(t: &DVector<f64>) -> DMatrix<f64>;
    fn compose_jac(&self, o: &Self) -> (Self, DMatrix<f64>, DMatrix<f64>);
    fn inverse_jac(&self) -> (Self, DMatrix<f64>);
    fn act(&self, p: &Self::Point) -> Self::Point;
    fn act_jac(&self, p: &Self::Point) -> (Self::Point, DMatrix<f64>, DMatrix<f64>);
    /// The action computed from the matrix representation.
    fn act_by_matrix(&self, p: &Self::Point) -> Self::Point;
    /// Homogeneous matrix representation.
    fn mat(&self) -> DMatrix<f64>;
    /// Rotation angle of a tangent (distance to the cut locus is `π − angle`).
    fn angle(t: &DVector<f64>) -> f64;
    /// A point from three numbers.
    fn point(v: &[f64; 3]) -> Self::Point;
}

fn dv(s: &[f64]) -> DVector<f64> {
    DVector::from_column_slice(s)
}

fn dm3(m: &Mat3) -> DMatrix<f64> {
    DMatrix::from_column_slice(3, 3, m.as_slice())
}

fn dm6(m: &Mat6) -> DMatrix<f64> {
    DMatrix::from_column_slice(6, 6, m.as_slice())
}

fn v3(t: &DVector<f64>) -> Vec3 {
    Vec3::new(t[0], t[1], t[2])
}

fn v6(t: &DVector<f64>) -> Vec6 {
    Vec6::from_column_slice(t.as_slice())
}

impl Manifold for SO3 {
    fn dim(&self) -> usize {
        3
    }
    fn plus(&self, d: &DVector<f64>) -> Self {
        self.rplus(&v3(d))
    }
    fn minus(&self, o: &Self) -> DVector<f64> {
        dv(self.rminus(o).as_slice())
    }
}

impl Group for SO3 {
    type Point = Vec3;
    const NAME: &'static str = "SO3";
    const DIM: usize = 3;
    fn identity() -> Self {
        SO3::identity()
    }
    fn compose(&self, o: &Self) -> Self {
        SO3::compose(self, o)
    }
    fn inverse(&self) -> Self {
        SO3::inverse(self)
    }
    fn exp(t: &DVector<f64>) -> Self {
        SO3::exp(&v3(t))
    }
    fn log(&self) -> DVector<f64> {
        dv(SO3::log(self).as_slice())
    }
    fn adj(&self) -> DMatrix<f64> {
        dm3(&SO3::adj(self))
    }
    fn rjac(t: &DVector<f64>) -> DMatrix<f64> {
        dm3(&so3::rjac(&v3(t)))
    }
    fn rjacinv(t: &DVector<f64>) -> DMatrix<f64> {
        dm3(&so3::rjacinv(&v3(t)))
    }
    fn ljac(t: &DVector<f64>) -> DMatrix<f64> {
        dm3(&so3::ljac(&v3(t)))
    }
    fn ljacinv(t: &DVector<f64>) -> DMatrix<f64> {
        dm3(&so3::ljacinv(&v3(t)))
    }
    fn compose_jac(&self, o: &Self) -> (Self, DMatrix<f64>, DMatrix<f64>) {
        let (z, a, b) = SO3::compose_jac(self, o);
        (z, dm3(&a), dm3(&b))
    }
    fn inverse_jac(&self) -> (Self, DMatrix<f64>) {
        let (z, a) = SO3::inverse_jac(self);
        (z, dm3(&a))
    }
    fn act(&self, p: &Vec3) -> Vec3 {
        SO3::act(self, p)
    }
    fn act_jac(&self, p: &Vec3) -> (Vec3, DMatrix<f64>, DMatrix<f64>) {
        let (q, a, b) = SO3::act_jac(self, p);
        (q, dm3(&a), dm3(&b))
    }
    fn act_by_matrix(&self, p: &Vec3) -> Vec3 {
        self.matrix() * p
    }
    fn mat(&self) -> DMatrix<f64> {
        dm3(self.matrix())
    }
    fn angle(t: &DVector<f64>) -> f64 {
        t.norm()
    }
    fn point(v: &[f64; 3]) -> Vec3 {
        Vec3::from(*v)
    }
}

impl Manifold for SE3 {
    fn dim(&self) -> usize {
        6
    }
    fn plus(&self, d: &DVector<f64>) -> Self {
        self.rplus(&v6(d))
    }
    fn minus(&self, o: &Self) -> DVector<f64> {
        dv(self.rminus(o).as_slice())
    }
}

impl Group for SE3 {
    type Point = Vec3;
    const NAME: &'static str = "SE3";
    const DIM: usize = 6;
    fn identity() -> Self {
        SE3::identity()
    }
    fn compose(&self, o: &Self) -> Self {
        SE3::compose(self, o)
    }
    fn inverse(&self) -> Self {
        SE3::inverse(self)
    }
    fn exp(t: &DVector<f64>) -> Self {
        SE3::exp(&v6(t))
    }
    fn log(&self) -> DVector<f64> {
        dv(SE3::log(self).as_slice())
    }
    fn adj(&self) -> DMatrix<f64> {
        dm6(&SE3::adj(self))
    }
    fn rjac(t: &DVector<f64>) -> DMatrix<f64> {
        dm6(&se3::rjac(&v6(t)))
    }
    fn rjacinv(t: &DVector<f64>) -> DMatrix<f64> {
        dm6(&se3::rjacinv(&v6(t)))
    }
    fn ljac(t: &DVector<f64>) -> DMatrix<f64> {
        dm6(&se3::ljac(&v6(t)))
    }
    fn ljacinv(t: &DVector<f64>) -> DMatrix<f64> {
        dm6(&se3::ljacinv(&v6(t)))
    }
    fn compose_jac(&self, o: &Self) -> (Self, DMatrix<f64>, DMatrix<f64>) {
        let (z, a, b) = SE3::compose_jac(self, o);
        (z, dm6(&a), dm6(&b))
    }
    fn inverse_jac(&self) -> (Self, DMatrix<f64>) {
        let (z, a) = SE3::inverse_jac(self);
        (z, dm6(&a))
    }
    fn act(&self, p: &Vec3) -> Vec3 {
        SE3::act(self, p)
    }
    fn act_jac(&self, p: &Vec3) -> (Vec3, DMatrix<f64>, DMatrix<f64>) {
        let (q, a, b) = SE3::act_jac(self, p);
        (q, DMatrix::from_column_slice(3, 6, a.as_slice()), dm3(&b))
    }
    fn act_by_matrix(&self, p: &Vec3) -> Vec3 {
        let h = self.matrix() * nalgebra::Vector4::new(p.x, p.y, p.z, 1.0);
        Vec3::new(h.x, h.y, h.z)
    }
    fn mat(&self) -> DMatrix<f64> {
        DMatrix::from_column_slice(4, 4, self.matrix().as_slice())
    }
    fn angle(t: &DVector<f64>) -> f64 {
        t.rows(3, 3).norm()
    }
    fn point(v: &[f64; 3]) -> Vec3 {
        Vec3::from(*v)
    }
}

impl Manifold for SO2 {
    fn dim(&self) -> usize {
        1
    }
    fn plus(&self, d: &DVector<f64>) -> Self {
        self.rplus(d[0])
    }
    fn minus(&self, o: &Self) -> DVector<f64> {
        dv(&[self.rminus(o)])
    }
}

impl Group for SO2 {
    type Point = Vector2<f64>;
    const NAME: &'static str = "SO2";
    const DIM: usize = 1;
    fn identity() -> Self {
        SO2::identity()
    }
    fn compose(&self, o: &Self) -> Self {
        SO2::compose(self, o)
    }
    fn inverse(&self) -> Self {
        SO2::inverse(self)
    }
    fn exp(t: &DVector<f64>) -> Self {
        SO2::exp(t[0])
    }
    fn log(&self) -> DVector<f64> {
        dv(&[SO2::log(self)])
    }
    fn adj(&self) -> DMatrix<f64> {
        DMatrix::from_element(1, 1, SO2::adj(self))
    }
    fn rjac(t: &DVector<f64>) -> DMatrix<f64> {
        DMatrix::from_element(1, 1, so2::rjac(t[0]))
    }
    fn rjacinv(t: &DVector<f64>) -> DMatrix<f64> {
        DMatrix::from_element(1, 1, so2::rjacinv(t[0]))
    }
    fn ljac(t: &DVector<f64>) -> DMatrix<f64> {
        Self::rjac(t)
    }
    fn ljacinv(t: &DVector<f64>) -> DMatrix<f64> {
        Self::rjacinv(t)
    }
    fn compose_jac(&self, o: &Self) -> (Self, DMatrix<f64>, DMatrix<f64>) {
        // SO(2) is abelian: both Jacobians are 1.
        (
            SO2::compose(self, o),
            DMatrix::identity(1, 1),
            DMatrix::identity(1, 1),
        )
    }
    fn inverse_jac(&self) -> (Self, DMatrix<f64>) {
        (SO2::inverse(self), -DMatrix::identity(1, 1))
    }
    fn act(&self, p: &Vector2<f64>) -> Vector2<f64> {
        SO2::act(self, p)
    }
    fn act_jac(&self, p: &Vector2<f64>) -> (Vector2<f64>, DMatrix<f64>, DMatrix<f64>) {
        // d(R(θ+ε)p)/dε = R·[0 −1; 1 0]·p.
        let q = SO2::act(self, p);
        let r = self.matrix();
        let j_self = r * Vector2::new(-p.y, p.x);
        (
            q,
            DMatrix::from_column_slice(2, 1, j_self.as_slice()),
            DMatrix::from_column_slice(2, 2, r.as_slice()),
        )
    }
    fn act_by_matrix(&self, p: &Vector2<f64>) -> Vector2<f64> {
        self.matrix() * p
    }
    fn mat(&self) -> DMatrix<f64> {
        DMatrix::from_column_slice(2, 2, self.matrix().as_slice())
    }
    fn angle(t: &DVector<f64>) -> f64 {
        t[0].abs()
    }
    fn point(v: &[f64; 3]) -> Vector2<f64> {
        Vector2::new(v[0], v[1])
    }
}

// ---------------------------------------------------------------------------------------------
// The generic helpers
// ---------------------------------------------------------------------------------------------

/// Central-difference Jacobian of `f` at `x`, on the manifolds: column `i` is
/// `(f(x ⊕ h·eᵢ) ⊖ f(x ⊕ −h·eᵢ)) / (2h)`.
fn fd_jacobian<X: Manifold, Y: Manifold>(x: &X, f: impl Fn(&X) -> Y, h: f64) -> DMatrix<f64> {
    let n = x.dim();
    let y0 = f(x);
    let m = y0.dim();
    let mut j = DMatrix::zeros(m, n);
    for i in 0..n {
        let mut e = DVector::zeros(n);
        e[i] = h;
        let yp = f(&x.plus(&e));
        e[i] = -h;
        let ym = f(&x.plus(&e));
        let d = yp.minus(&ym) / (2.0 * h);
        j.set_column(i, &d);
    }
    j
}

/// Asserts `‖a − b‖ ≤ tol·max(1, ‖a‖)` (Frobenius norms).
#[track_caller]
fn assert_mat_close(ctx: &str, a: &DMatrix<f64>, b: &DMatrix<f64>, tol: f64) {
    assert_eq!(a.shape(), b.shape(), "{ctx}: shape");
    let err = (a - b).norm();
    let scale = a.norm().max(1.0);
    assert!(
        err <= tol * scale,
        "{ctx}: ‖a − b‖ = {err:e} > {tol:e}·{scale}\n a = {a:.9}\n b = {b:.9}"
    );
}

/// Asserts that the analytic Jacobian `j` matches the central-difference one, and that the
/// first-order expansion `f(x ⊕ w) ≈ f(x) ⊕ J·w` holds for a small `w` (|w| ≈ `w_size`, 1e-4 unless
/// the point is near a discontinuity of `f`).
#[track_caller]
fn check_jacobian<X: Manifold, Y: Manifold>(
    ctx: &str,
    x: &X,
    f: impl Fn(&X) -> Y,
    j: &DMatrix<f64>,
    h: f64,
    w_size: f64,
) {
    let fd = fd_jacobian(x, &f, h);
    assert_mat_close(ctx, j, &fd, 1e-6);
    let n = x.dim();
    let w = DVector::from_fn(n, |i, _| w_size * (0.3 + 0.7 * ((i as f64) * 1.7).sin()));
    let lhs = f(&x.plus(&w));
    let rhs = f(x).plus(&(j * &w));
    let err = lhs.minus(&rhs).norm();
    let bound = 1e-6 * j.norm().max(1.0);
    assert!(
        err <= bound,
        "{ctx}: first-order check error {err:e} > {bound:e}"
    );
}

/// Step for finite differences of `Log` at a point with rotation angle `angle`: keep `X·Exp(±h·eᵢ)`
/// on the same side of the cut locus at `θ = π`. `None` when the point is (numerically) on it.
fn log_step(angle: f64) -> Option<f64> {
    let margin = PI - angle;
    if margin < 1e-8 {
        None
    } else {
        Some((0.1 * margin).min(1e-6))
    }
}

/// Every group check, written once: exp/log, inverse, Ad, act, and all Jacobians at `x`, `y`, `tau`, `p`.
fn check_group<G: Group>(x: &G, y: &G, tau: &DVector<f64>, p: &G::Point) {
    let name = G::NAME;
    let n = G::DIM;
    let eye = DMatrix::<f64>::identity(n, n);
    let h = 1e-6;
    let w = 1e-4;

    // exp(log X) = X.
    assert_mat_close(
        &format!("{name} exp(log X)"),
        &G::exp(&x.log()).mat(),
        &x.mat(),
        1e-12,
    );
    // log(exp τ) = τ inside the injectivity radius.
    if G::angle(tau) < PI - 1e-9 {
        let back = G::exp(tau).log();
        let err = (&back - tau).norm();
        assert!(
            err <= 1e-9 * tau.norm().max(1.0),
            "{name} log(exp τ) = {back} ≠ {tau}"
        );
    }
    // X·X⁻¹ = X⁻¹·X = I.
    let id = G::identity().mat();
    assert_mat_close(
        &format!("{name} X·X⁻¹"),
        &x.compose(&x.inverse()).mat(),
        &id,
        1e-12,
    );
    assert_mat_close(
        &format!("{name} X⁻¹·X"),
        &x.inverse().compose(x).mat(),
        &id,
        1e-12,
    );
    // Ad consistent with compose: X·Exp(τ) = Exp(Ad_X τ)·X.
    let lhs = x.compose(&G::exp(tau));
    let rhs = G::exp(&(x.adj() * tau)).compose(x);
    assert_mat_close(
        &format!("{name} X·Exp(τ) = Exp(Ad τ)·X"),
        &lhs.mat(),
        &rhs.mat(),
        1e-10,
    );
    // rplus / rminus round trips.
    assert_mat_close(
        &format!("{name} Y ⊕ (X ⊖ Y)"),
        &y.plus(&x.minus(y)).mat(),
        &x.mat(),
        1e-10,
    );
    if G::angle(tau) < PI - 1e-9 {
        let back = x.plus(tau).minus(x);
        assert!(
            (&back - tau).norm() <= 1e-9 * tau.norm().max(1.0),
            "{name} (X ⊕ τ) ⊖ X"
        );
    }
    // act consistent with the matrix.
    let q = x.act(p);
    let qm = x.act_by_matrix(p);
    let origin = G::point(&[0.0; 3]);
    let q_norm = q.minus(&origin).norm();
    assert!(
        q.minus(&qm).norm() <= 1e-12 * (1.0 + q_norm),
        "{name} act vs matrix"
    );

    // J_r: Exp(τ + δ) ≈ Exp(τ)·Exp(J_r δ); τ is a Euclidean input, the output is on the group.
    let jr = G::rjac(tau);
    check_jacobian(
        &format!("{name} J_r at {tau}"),
        tau,
        |t: &DVector<f64>| G::exp(t),
        &jr,
        h,
        w,
    );
    // J_r⁻¹: J_r·J_r⁻¹ = I, and d Log(X·Exp(δ))/dδ = J_r⁻¹(Log X).
    let jri = G::rjacinv(tau);
    assert_mat_close(
        &format!("{name} J_r·J_r⁻¹ at {tau}"),
        &(&jr * &jri),
        &eye,
        1e-10,
    );
    let lx = x.log();
    if let Some(hl) = log_step(G::angle(&lx)) {
        check_jacobian(
            &format!("{name} J_r⁻¹ via Log at {lx}"),
            x,
            |z: &G| z.log(),
            &G::rjacinv(&lx),
            hl,
            hl,
        );
    }
    // J_l: Exp(τ + δ) ≈ Exp(J_l δ)·Exp(τ), i.e. J_l = Ad(Exp τ)·J_r, and J_l·J_l⁻¹ = I.
    let jl = G::ljac(tau);
    assert_mat_close(
        &format!("{name} J_l = Ad(Exp τ)·J_r"),
        &jl,
        &(G::exp(tau).adj() * &jr),
        1e-10,
    );
    assert_mat_close(
        &format!("{name} J_l·J_l⁻¹"),
        &(&jl * G::ljacinv(tau)),
        &eye,
        1e-10,
    );

    // Ad as a Jacobian: d(X·Exp(ε)·X⁻¹)/dε at ε = 0 (left-trivialised output at the identity).
    let ad = x.adj();
    let conj = |e: &DVector<f64>| x.compose(&G::exp(e)).compose(&x.inverse());
    check_jacobian(&format!("{name} Ad"), &DVector::zeros(n), conj, &ad, h, w);

    // compose, both arguments.
    let (z, j_x, j_y) = x.compose_jac(y);
    assert_mat_close(
        &format!("{name} compose_jac value"),
        &z.mat(),
        &x.compose(y).mat(),
        1e-14,
    );
    check_jacobian(
        &format!("{name} J compose/self"),
        x,
        |a: &G| a.compose(y),
        &j_x,
        h,
        w,
    );
    check_jacobian(
        &format!("{name} J compose/other"),
        y,
        |b: &G| x.compose(b),
        &j_y,
        h,
        w,
    );
    // inverse.
    let (xi, j_inv) = x.inverse_jac();
    assert_mat_close(
        &format!("{name} inverse_jac value"),
        &xi.mat(),
        &x.inverse().mat(),
        1e-14,
    );
    check_jacobian(
        &format!("{name} J inverse"),
        x,
        |a: &G| a.inverse(),
        &j_inv,
        h,
        w,
    );
    // act, both arguments.
    let (q2, j_s, j_p) = x.act_jac(p);
    assert!(
        q2.minus(&q).norm() <= 1e-14 * (1.0 + q_norm),
        "{name} act_jac value"
    );
    check_jacobian(
        &format!("{name} J act/self"),
        x,
        |a: &G| a.act(p),
        &j_s,
        h,
        w,
    );
    check_jacobian(
        &format!("{name} J act/point"),
        p,
        |b: &G::Point| x.act(b),
        &j_p,
        h,
        w,
    );
}

// ---------------------------------------------------------------------------------------------
// Test states
// ---------------------------------------------------------------------------------------------

/// Unit vector from spherical angles.
fn unit(polar: f64, azimuth: f64) -> Vec3 {
    Vec3::new(
        polar.sin() * azimuth.cos(),
        polar.sin() * azimuth.sin(),
        polar.cos(),
    )
}

/// Rotation vectors at the special places: identity, ~1e-8, moderate, within 1e-6 of π, exactly π.
fn special_rotvecs() -> Vec<Vec3> {
    let a = unit(1.1, 2.3);
    vec![
        Vec3::zeros(),
        Vec3::new(1e-8, 0.0, 0.0),
        a * 1e-8,
        Vec3::new(3e-9, -7e-9, 2e-9),
        a * 1e-4,
        a * 0.3,
        Vec3::new(0.4, -1.1, 0.7),
        a * 2.5,
        Vec3::x() * (PI - 1e-6),
        Vec3::y() * (PI - 1e-6),
        Vec3::z() * (PI - 5e-7),
        a * (PI - 1e-6),
        unit(0.3, -1.0) * (PI - 1e-7),
        Vec3::x() * PI,
        Vec3::z() * PI,
        a * PI,
    ]
}

fn special_translations() -> Vec<Vec3> {
    vec![
        Vec3::zeros(),
        Vec3::new(1e-8, -2e-8, 0.0),
        Vec3::new(0.3, -1.2, 2.0),
        Vec3::new(-5.0, 0.5, 0.1),
    ]
}

fn se3_tangent(rho: &Vec3, phi: &Vec3) -> DVector<f64> {
    dv(&[rho.x, rho.y, rho.z, phi.x, phi.y, phi.z])
}

#[test]
fn so3_special_states() {
    let rv = special_rotvecs();
    let p = Vec3::new(0.5, -1.5, 2.0);
    for (i, a) in rv.iter().enumerate() {
        let b = &rv[(i * 7 + 3) % rv.len()];
        let x = SO3::exp(a);
        let y = SO3::exp(b);
        check_group::<SO3>(&x, &y, &dv(a.as_slice()), &p);
        // Also with the tangent at the other special place and at the identity.
        check_group::<SO3>(&y, &x, &dv(b.as_slice()), &p);
        check_group::<SO3>(&SO3::identity(), &x, &dv(a.as_slice()), &Vec3::zeros());
    }
}

#[test]
fn se3_special_states() {
    let rv = special_rotvecs();
    let ts = special_translations();
    let p = Vec3::new(0.5, -1.5, 2.0);
    for (i, phi) in rv.iter().enumerate() {
        for (k, rho) in ts.iter().enumerate() {
            let tau = se3_tangent(rho, phi);
            let x = SE3::new(SO3::exp(phi), ts[(k + 1) % ts.len()]);
            let y = SE3::exp(&v6(&se3_tangent(
                &ts[(k + 2) % ts.len()],
                &rv[(i * 5 + 1) % rv.len()],
            )));
            check_group::<SE3>(&x, &y, &tau, &p);
            check_group::<SE3>(&SE3::identity(), &x, &tau, &Vec3::zeros());
        }
    }
}

#[test]
fn so2_special_states() {
    let angles = [0.0, 1e-8, -1e-8, 0.3, -2.0, PI - 1e-6, -(PI - 1e-6), PI];
    let p = Vector2::new(0.7, -1.3);
    for (i, &a) in angles.iter().enumerate() {
        let b = angles[(i + 3) % angles.len()];
        check_group::<SO2>(&SO2::exp(a), &SO2::exp(b), &dv(&[a]), &p);
    }
}

// ---------------------------------------------------------------------------------------------
// Property tests at random states
// ---------------------------------------------------------------------------------------------

/// Rotation vector with a random axis and an angle in `[0, max]`.
fn rotvec(max: f64) -> impl Strategy<Value = Vec3> {
    (0.0..PI, -PI..PI, 0.0..max).prop_map(|(p, a, t)| unit(p, a) * t)
}

/// Rotation vector within 1e-6 of π (random axis).
fn rotvec_near_pi() -> impl Strategy<Value = Vec3> {
    (0.0..PI, -PI..PI, 0.0..1e-6).prop_map(|(p, a, d)| unit(p, a) * (PI - d))
}

/// Rotation vector of a random size class: tiny, ordinary, or near π.
fn rotvec_any() -> impl Strategy<Value = Vec3> {
    prop_oneof![rotvec(PI - 1e-3), rotvec(1e-7), rotvec_near_pi(),]
}

fn vec3(r: f64) -> impl Strategy<Value = Vec3> {
    prop::array::uniform3(-r..r).prop_map(Vec3::from)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn so3_random(a in rotvec_any(), b in rotvec_any(), t in rotvec_any(), p in vec3(3.0)) {
        check_group::<SO3>(&SO3::exp(&a), &SO3::exp(&b), &dv(t.as_slice()), &p);
    }

    #[test]
    fn se3_random(a in rotvec_any(), b in rotvec_any(), t in rotvec_any(),
                  ta in vec3(3.0), tb in vec3(3.0), rho in vec3(3.0), p in vec3(3.0)) {
        let x = SE3::new(SO3::exp(&a), ta);
        let y = SE3::new(SO3::exp(&b), tb);
        check_group::<SE3>(&x, &y, &se3_tangent(&rho, &t), &p);
    }

    #[test]
    fn so2_random(a in -PI..PI, b in -PI..PI, t in -3.0..3.0f64, px in -3.0..3.0f64, py in -3.0..3.0f64) {
        check_group::<SO2>(&SO2::exp(a), &SO2::exp(b), &dv(&[t]), &Vector2::new(px, py));
    }

    #[test]
    fn so3_quaternion_round_trip(a in rotvec(PI)) {
        let r = SO3::exp(&a);
        let q = r.to_quaternion_wxyz();
        let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        prop_assert!((n - 1.0).abs() < 1e-14 && q[0] >= 0.0);
        let r2 = SO3::from_quaternion_wxyz(&q);
        prop_assert!((r.matrix() - r2.matrix()).norm() < 1e-14);
        // Quaternion → rotation → quaternion, from an unnormalised quaternion with w ≥ 0.
        let q0 = [0.5 + q[0], 2.0 * q[1], 2.0 * q[2], 2.0 * q[3]];
        let n0 = q0.iter().map(|v| v * v).sum::<f64>().sqrt();
        let q1 = SO3::from_quaternion_wxyz(&q0).to_quaternion_wxyz();
        for k in 0..4 {
            prop_assert!((q1[k] - q0[k] / n0).abs() < 1e-14);
        }
    }

    #[test]
    fn so3_from_matrix_projects(a in rotvec(PI), noise in prop::array::uniform9(-1e-3..1e-3f64)) {
        let r = SO3::exp(&a);
        // A rotation projects onto itself.
        prop_assert!((SO3::from_matrix(r.matrix()).matrix() - r.matrix()).norm() < 1e-13);
        // A perturbed one projects onto a rotation close to it.
        let m = r.matrix() + Mat3::from_row_slice(&noise);
        let p = SO3::from_matrix(&m);
        let pm = p.matrix();
        prop_assert!((pm.transpose() * pm - Mat3::identity()).norm() < 1e-13);
        prop_assert!((pm.determinant() - 1.0).abs() < 1e-13);
        prop_assert!((pm - r.matrix()).norm() < 1e-2);
        // renormalize() brings a drifted matrix back onto SO(3), close to the original.
        let mut d = SO3::from_matrix_unchecked(m);
        d.renormalize();
        let dm = d.matrix();
        prop_assert!((dm.transpose() * dm - Mat3::identity()).norm() < 1e-13);
        prop_assert!((dm.determinant() - 1.0).abs() < 1e-13);
        prop_assert!((dm - r.matrix()).norm() < 1e-2);
    }

    #[test]
    fn se3_log_exp_and_matrix_exponential(phi in rotvec(PI - 1e-3), rho in vec3(3.0)) {
        let tau = Vec6::new(rho.x, rho.y, rho.z, phi.x, phi.y, phi.z);
        let t = SE3::exp(&tau);
        // Exp agrees with the matrix exponential of the hat.
        let expm: Matrix4<f64> = se3::hat(&tau).exp();
        prop_assert!((t.matrix() - expm).norm() < 1e-10);
        prop_assert!((se3::vee(&se3::hat(&tau)) - tau).norm() == 0.0);
        let expm3: Mat3 = so3::hat(&phi).exp();
        prop_assert!((SO3::exp(&phi).matrix() - expm3).norm() < 1e-12);
    }

    #[test]
    fn se3_rjac_matches_ad_series(phi in rotvec(1.5), rho in vec3(2.0)) {
        // J_r(τ) = Σ_k (−1)^k/(k+1)! ad(τ)^k (DESIGN §4, Φ in eq. 7).
        let tau = Vec6::new(rho.x, rho.y, rho.z, phi.x, phi.y, phi.z);
        let a = se3::ad(&tau);
        let mut term = Mat6::identity();
        let mut sum = Mat6::identity();
        for k in 1..60 {
            term = -term * a / ((k + 1) as f64);
            sum += term;
        }
        prop_assert!((se3::rjac(&tau) - sum).norm() < 1e-10 * sum.norm());
    }

    #[test]
    fn product_round_trips(
        a in rotvec_any(), b in rotvec_any(), rho in vec3(2.0), c in rotvec_any(), d in rotvec_any(),
        e in -3.0..3.0f64, f in -3.0..3.0f64, g in -5.0..5.0f64, hh in -5.0..5.0f64,
        tau in prop::array::uniform12(-1.0..1.0f64),
    ) {
        let kinds = [FactorKind::SE3, FactorKind::SO3, FactorKind::SO2, FactorKind::R];
        let pg = ProductGroup::new(&kinds);
        prop_assert_eq!(pg.dim(), 11);
        prop_assert_eq!(pg.offsets(), &[0, 6, 9, 10][..]);
        let x = vec![
            Element::SE3(SE3::new(SO3::exp(&a), rho)),
            Element::SO3(SO3::exp(&c)),
            Element::SO2(SO2::exp(e)),
            Element::R(g),
        ];
        let y = vec![
            Element::SE3(SE3::new(SO3::exp(&b), -rho)),
            Element::SO3(SO3::exp(&d)),
            Element::SO2(SO2::exp(f)),
            Element::R(hh),
        ];
        // (x ⊕ τ) ⊖ x = τ for |φ| < π.
        let t = &tau[..11];
        let mut xp = x.clone();
        pg.rplus(&mut xp, t);
        let mut out = [0.0; 11];
        pg.rminus(&xp, &x, &mut out);
        for k in 0..11 {
            prop_assert!((out[k] - t[k]).abs() < 1e-9, "factor tangent {} : {} vs {}", k, out[k], t[k]);
        }
        // y ⊕ (x ⊖ y) = x.
        pg.rminus(&x, &y, &mut out);
        let mut yp = y.clone();
        pg.rplus(&mut yp, &out);
        let mut back = [0.0; 11];
        pg.rminus(&yp, &x, &mut back);
        prop_assert!(back.iter().all(|v| v.abs() < 1e-9), "{:?}", back);
        // Per-factor operations agree with the underlying groups.
        for (i, (xi, &k)) in x.iter().zip(&kinds).enumerate() {
            let o = pg.offsets()[i];
            let ti = &t[o..o + k.dim()];
            prop_assert_eq!(xi.kind(), k);
            prop_assert_eq!(xi.dim(), k.dim());
            let mut l = [0.0; 6];
            xi.log(&mut l);
            let e1 = Element::exp(k, &l[..k.dim()]);
            let mut d1 = [0.0; 6];
            e1.rminus(xi, &mut d1[..k.dim()]);
            prop_assert!(d1.iter().all(|v| v.abs() < 1e-9), "exp(log) {:?}", d1);
            let mut d2 = [0.0; 6];
            let mut xm = *xi;
            xm.rplus_mut(ti);
            xm.rminus(&xi.rplus(ti), &mut d2[..k.dim()]);
            prop_assert!(d2.iter().all(|v| v.abs() < 1e-15));
            check_factor_matrices(k, xi, ti);
        }
    }
}

/// `Element::adj`, `product::rjac`, `rjacinv`, `adj_exp_neg` against the underlying groups,
/// with the rest of the 6×6 block zero.
fn check_factor_matrices(k: FactorKind, x: &Element, tau: &[f64]) {
    let n = k.dim();
    let (ad, jr, jri, aen) = match (k, x) {
        (FactorKind::SE3, Element::SE3(t)) => {
            let v = Vec6::from_column_slice(tau);
            (
                t.adj(),
                se3::rjac(&v),
                se3::rjacinv(&v),
                SE3::exp(&-v).adj(),
            )
        }
        (FactorKind::SO3, Element::SO3(r)) => {
            let v = Vec3::from_column_slice(tau);
            let e = |m: Mat3| {
                let mut o = Mat6::zeros();
                o.fixed_view_mut::<3, 3>(0, 0).copy_from(&m);
                o
            };
            (
                e(r.adj()),
                e(so3::rjac(&v)),
                e(so3::rjacinv(&v)),
                e(SO3::exp(&-v).adj()),
            )
        }
        _ => {
            let mut o = Mat6::zeros();
            o[(0, 0)] = 1.0;
            (o, o, o, o)
        }
    };
    assert!((x.adj() - ad).norm() < 1e-15, "{k:?} adj");
    assert!((product::rjac(k, tau) - jr).norm() < 1e-15, "{k:?} rjac");
    assert!(
        (product::rjacinv(k, tau) - jri).norm() < 1e-15,
        "{k:?} rjacinv"
    );
    assert!(
        (product::adj_exp_neg(k, tau) - aen).norm() < 1e-15,
        "{k:?} adj_exp_neg"
    );
    // adj_exp_neg(τ) = Ad(Exp(−τ)) = Ad(Exp(τ))⁻¹.
    let fwd = Element::exp(k, tau).adj();
    let prod = product::adj_exp_neg(k, tau) * fwd;
    let mut eye = Mat6::zeros();
    for i in 0..n {
        eye[(i, i)] = 1.0;
    }
    assert!((prod - eye).norm() < 1e-10, "{k:?} Ad(Exp(−τ))·Ad(Exp(τ))");
}

// ---------------------------------------------------------------------------------------------
// Plain tests
// ---------------------------------------------------------------------------------------------

/// Asserts that `phi` has angle π (to `tol`) and is parallel to `axis` up to sign.
#[track_caller]
fn assert_pi_about(phi: &Vec3, axis: &Vec3, tol: f64) {
    let a = axis.normalize();
    assert!((phi.norm() - PI).abs() <= tol, "angle {} ≠ π", phi.norm());
    let c = phi.normalize().dot(&a).abs();
    assert!((1.0 - c).abs() <= tol, "axis {phi} not parallel to {a}");
}

#[test]
fn so3_log_of_exact_pi_rotations() {
    // Exactly representable π rotations R = 2aaᵀ − I about the coordinate axes.
    for (m, axis) in [
        (Mat3::from_diagonal(&Vec3::new(1.0, -1.0, -1.0)), Vec3::x()),
        (Mat3::from_diagonal(&Vec3::new(-1.0, 1.0, -1.0)), Vec3::y()),
        (Mat3::from_diagonal(&Vec3::new(-1.0, -1.0, 1.0)), Vec3::z()),
    ] {
        let phi = SO3::from_matrix_unchecked(m).log();
        assert_pi_about(&phi, &axis, 1e-15);
        assert_eq!(phi.norm(), PI, "exact π rotation must give angle exactly π");
    }
    // Random axes: R = 2aaᵀ − I, via from_axis_angle and via exp.
    for axis in [
        unit(1.1, 2.3),
        unit(0.2, -0.7),
        unit(2.9, 1.0),
        Vec3::new(1.0, 1.0, 1.0).normalize(),
    ] {
        let m = axis * axis.transpose() * 2.0 - Mat3::identity();
        assert_pi_about(&SO3::from_matrix_unchecked(m).log(), &axis, 1e-14);
        assert_pi_about(&SO3::from_axis_angle(&(axis * 3.0), PI).log(), &axis, 1e-14);
        assert_pi_about(&SO3::exp(&(axis * PI)).log(), &axis, 1e-14);
        // Within 1e-6 of π the full rotation vector (sign included) is recovered.
        for d in [1e-6, 3e-7, 1e-8] {
            let phi = axis * (PI - d);
            let back = SO3::exp(&phi).log();
            assert!(
                (back - phi).norm() < 1e-10,
                "log(exp φ) near π: {back} vs {phi}"
            );
            let back = SO3::exp(&-phi).log();
            assert!(
                (back + phi).norm() < 1e-10,
                "log(exp −φ) near π: {back} vs {}",
                -phi
            );
        }
    }
}

#[test]
fn so3_small_angles() {
    for phi in [
        Vec3::zeros(),
        Vec3::new(1e-8, 0.0, 0.0),
        Vec3::new(1e-12, -3e-12, 2e-13),
        Vec3::new(1e-300, 0.0, 0.0),
    ] {
        let r = SO3::exp(&phi);
        let expected = Mat3::identity() + so3::hat(&phi);
        assert!((r.matrix() - expected).norm() < 1e-16 + phi.norm_squared());
        assert!((r.log() - phi).norm() <= 1e-15 * phi.norm().max(1e-300));
        let j = so3::rjac(&phi);
        assert!((j - (Mat3::identity() - so3::hat(&phi) * 0.5)).norm() < 1e-15);
    }
    // The series and closed-form branches meet continuously at the threshold.
    let a = unit(0.4, 0.9);
    for f in [so3::rjac, so3::rjacinv, so3::ljac, so3::ljacinv] {
        let lo = f(&(a * (1e-2 * (1.0 - 1e-15))));
        let hi = f(&(a * (1e-2 * (1.0 + 1e-15))));
        assert!(
            (lo - hi).norm() < 1e-13,
            "SO(3) Jacobian jumps by {:e}",
            (lo - hi).norm()
        );
    }
    for th in [1e-2, 0.5] {
        let lo = se3::rjac(&Vec6::new(1.0, -2.0, 3.0, 0.0, 0.0, th * (1.0 - 1e-15)));
        let hi = se3::rjac(&Vec6::new(1.0, -2.0, 3.0, 0.0, 0.0, th * (1.0 + 1e-15)));
        assert!(
            (lo - hi).norm() < 1e-13,
            "SE(3) J_r jumps by {:e} at {th}",
            (lo - hi).norm()
        );
    }
}

#[test]
fn so3_hat_vee_and_rpy() {
    let v = Vec3::new(0.3, -1.2, 2.5);
    let w = Vec3::new(-0.7, 0.4, 1.1);
    assert_eq!(so3::vee(&so3::hat(&v)), v);
    assert!((so3::hat(&v) * w - v.cross(&w)).norm() < 1e-15);
    // URDF rpy: R = Rz(yaw)·Ry(pitch)·Rx(roll).
    let (r, p, y) = (0.3, -0.8, 2.1);
    let expected = SO3::from_axis_angle(&Vec3::z(), y)
        .compose(&SO3::from_axis_angle(&Vec3::y(), p))
        .compose(&SO3::from_axis_angle(&Vec3::x(), r));
    assert!((SO3::from_rpy(r, p, y).matrix() - expected.matrix()).norm() < 1e-14);
    let t = SE3::from_xyz_rpy(&[1.0, 2.0, 3.0], &[r, p, y]);
    assert!((t.rotation() - expected.matrix()).norm() < 1e-14);
    assert_eq!(*t.translation(), Vec3::new(1.0, 2.0, 3.0));
    // Axis is normalised inside; zero axis gives the identity.
    assert!((SO3::from_axis_angle(&(Vec3::z() * 5.0), 0.5).log() - Vec3::z() * 0.5).norm() < 1e-15);
    assert_eq!(SO3::from_axis_angle(&Vec3::zeros(), 1.0), SO3::identity());
    // from_matrix of a reflection still returns a proper rotation.
    let refl = Mat3::from_diagonal(&Vec3::new(1.0, 1.0, -1.0));
    assert!((SO3::from_matrix(&refl).matrix().determinant() - 1.0).abs() < 1e-14);
    // Quaternions: identity and a π rotation about x.
    assert_eq!(SO3::identity().to_quaternion_wxyz(), [1.0, 0.0, 0.0, 0.0]);
    let qx = SO3::from_matrix_unchecked(Mat3::from_diagonal(&Vec3::new(1.0, -1.0, -1.0)))
        .to_quaternion_wxyz();
    assert_eq!(qx, [0.0, 1.0, 0.0, 0.0]);
    assert_eq!(SO3::from_quaternion_wxyz(&[0.0; 4]), SO3::identity());
}

#[test]
fn se3_small_adjoint_is_the_bracket() {
    let a = Vec6::new(0.3, -1.2, 2.5, 0.4, 0.1, -0.9);
    let b = Vec6::new(-0.7, 0.4, 1.1, -0.2, 0.8, 0.3);
    let (ha, hb) = (se3::hat(&a), se3::hat(&b));
    let bracket = se3::vee(&(ha * hb - hb * ha));
    assert!((se3::ad(&a) * b - bracket).norm() < 1e-14);
    // Ad(Exp τ) = exp(ad τ).
    let big: Mat6 = se3::ad(&a).exp();
    assert!((SE3::exp(&a).adj() - big).norm() < 1e-10);
}

#[test]
fn so2_wraps_into_minus_pi_pi() {
    assert_eq!(SO2::exp(PI).log(), PI);
    assert_eq!(SO2::exp(-PI).log(), PI);
    assert!((SO2::exp(3.0 * PI / 2.0).log() + PI / 2.0).abs() < 1e-15);
    assert!((SO2::exp(0.3).rminus(&SO2::exp(-0.2)) - 0.5).abs() < 1e-15);
    assert!((SO2::exp(3.0).rminus(&SO2::exp(-3.0)) - (6.0 - 2.0 * PI)).abs() < 1e-14);
    let r = SO2::exp(0.7);
    assert_eq!(r.angle(), r.log());
    assert!((r.cos() - 0.7f64.cos()).abs() < 1e-16 && (r.sin() - 0.7f64.sin()).abs() < 1e-16);
}

#[test]
fn rn_plus_minus() {
    let mut x = [1.0, 2.0, 3.0];
    rn::rplus(&mut x, &[0.5, -1.0, 2.0]);
    assert_eq!(x, [1.5, 1.0, 5.0]);
    let mut out = [0.0; 3];
    rn::rminus(&x, &[1.0, 1.0, 1.0], &mut out);
    assert_eq!(out, [0.5, 0.0, 4.0]);
}

#[test]
fn product_layout_and_identity() {
    let kinds = [
        FactorKind::SE3,
        FactorKind::SO3,
        FactorKind::SO3,
        FactorKind::SO2,
        FactorKind::R,
    ];
    let pg = ProductGroup::new(&kinds);
    assert_eq!(pg.kinds(), &kinds);
    assert_eq!(pg.offsets(), &[0, 6, 9, 12, 13]);
    assert_eq!(pg.dim(), 14);
    let id = pg.identity();
    assert_eq!(id.len(), 5);
    for (e, &k) in id.iter().zip(&kinds) {
        assert_eq!(*e, Element::identity(k));
        let mut l = [1.0; 6];
        e.log(&mut l);
        assert!(l[..k.dim()].iter().all(|v| *v == 0.0));
    }
    assert_eq!(
        [
            FactorKind::SE3.dim(),
            FactorKind::SO3.dim(),
            FactorKind::SO2.dim(),
            FactorKind::R.dim()
        ],
        [6, 3, 1, 1]
    );
}
