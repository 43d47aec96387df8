//! The position part of the state, `G_pos = SE(3) × SO(3)^a × SO(2)^b × R^c` (paper eq. 5).
//!
//! A state is a slice of [`Element`]s; its tangent is one flat `f64` slice, the factors' tangents
//! concatenated in order (offsets from [`ProductGroup::offsets`]). Per-factor matrices are returned
//! as a [`Mat6`] whose top-left `dim × dim` block is meaningful and whose rest is zero.

use nalgebra::{SMatrix, SVector};

use super::{LieGroup, Mat6, Rn, SE3, SO2, SO3};

/// The kind of one factor of the product group.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FactorKind {
    /// A rigid transform (floating base), tangent `[ρ; φ]`.
    SE3,
    /// A 3-D rotation (ball joint).
    SO3,
    /// A planar rotation (revolute joint).
    SO2,
    /// A real line (prismatic joint or other scalar).
    R,
}

impl FactorKind {
    /// Tangent dimension: 6, 3, 1, 1.
    #[inline]
    pub const fn dim(self) -> usize {
        match self {
            FactorKind::SE3 => 6,
            FactorKind::SO3 => 3,
            FactorKind::SO2 | FactorKind::R => 1,
        }
    }
}

/// Copies the first `N` entries of `tau` (zero-padded if short; a debug assertion checks the length).
#[inline]
fn take<const N: usize>(tau: &[f64]) -> [f64; N] {
    debug_assert!(
        tau.len() >= N,
        "tangent slice too short: {} < {}",
        tau.len(),
        N
    );
    let mut a = [0.0; N];
    for (ai, ti) in a.iter_mut().zip(tau) {
        *ai = *ti;
    }
    a
}

/// Writes `src` into the front of `out` (truncated if short; a debug assertion checks the length).
#[inline]
fn put(src: &[f64], out: &mut [f64]) {
    debug_assert!(
        out.len() >= src.len(),
        "output slice too short: {} < {}",
        out.len(),
        src.len()
    );
    for (o, s) in out.iter_mut().zip(src) {
        *o = *s;
    }
}

/// The tangent made of the first `N` entries of `tau`.
#[inline]
fn tangent<const N: usize>(tau: &[f64]) -> SVector<f64, N> {
    SVector::from(take::<N>(tau))
}

/// A `Mat6` with `m` in its top-left `N × N` block and zeros elsewhere.
#[inline]
fn embed<const N: usize>(m: &SMatrix<f64, N, N>) -> Mat6 {
    let mut out = Mat6::zeros();
    out.fixed_view_mut::<N, N>(0, 0).copy_from(m);
    out
}

/// A factor group `G` with tangent `R^N`: the per-factor operations, written once for every kind.
trait Factor<const N: usize>: LieGroup<Tangent = SVector<f64, N>, Jac = SMatrix<f64, N, N>> {
    /// `Exp(τ)` with `τ` the first `N` entries of `tau`.
    #[inline]
    fn exp_slice(tau: &[f64]) -> Self {
        Self::exp(&tangent::<N>(tau), None)
    }
    /// `X·Exp(τ)` with `τ` the first `N` entries of `tau`.
    #[inline]
    fn rplus_slice(&self, tau: &[f64]) -> Self {
        self.rplus(&tangent::<N>(tau), None, None)
    }
    /// `self ⊖ other` into the front of `out`.
    #[inline]
    fn rminus_slice(&self, other: &Self, out: &mut [f64]) {
        put(self.rminus(other, None, None).as_slice(), out);
    }
    /// `Log(self)` into the front of `out`.
    #[inline]
    fn log_slice(&self, out: &mut [f64]) {
        put(self.log(None).as_slice(), out);
    }
    /// `Ad(self)`, embedded in a `Mat6`.
    #[inline]
    fn adjoint6(&self) -> Mat6 {
        embed(&self.adjoint())
    }
    /// `J_r(τ)`, embedded in a `Mat6`.
    #[inline]
    fn rjac6(tau: &[f64]) -> Mat6 {
        embed(&Self::rjac(&tangent::<N>(tau)))
    }
    /// `J_r⁻¹(τ)`, embedded in a `Mat6`.
    #[inline]
    fn rjacinv6(tau: &[f64]) -> Mat6 {
        embed(&Self::rjacinv(&tangent::<N>(tau)))
    }
    /// `Ad(Exp(−τ))`, embedded in a `Mat6`.
    #[inline]
    fn adj_exp_neg6(tau: &[f64]) -> Mat6 {
        embed(&Self::exp(&-tangent::<N>(tau), None).adjoint())
    }
}

impl<G, const N: usize> Factor<N> for G where
    G: LieGroup<Tangent = SVector<f64, N>, Jac = SMatrix<f64, N, N>>
{
}

/// `R` as the one-dimensional group [`Rn<1>`].
#[inline]
fn r1(x: f64) -> Rn<1> {
    Rn(SVector::from([x]))
}

/// One factor of a product-group element.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Element {
    /// A rigid transform.
    SE3(SE3),
    /// A 3-D rotation.
    SO3(SO3),
    /// A planar rotation.
    SO2(SO2),
    /// A real number.
    R(f64),
}

impl Element {
    /// The identity element of the given kind.
    #[inline]
    pub fn identity(kind: FactorKind) -> Element {
        match kind {
            FactorKind::SE3 => Element::SE3(SE3::identity()),
            FactorKind::SO3 => Element::SO3(SO3::identity()),
            FactorKind::SO2 => Element::SO2(SO2::identity()),
            FactorKind::R => Element::R(0.0),
        }
    }

    /// The kind of this element.
    #[inline]
    pub fn kind(&self) -> FactorKind {
        match self {
            Element::SE3(_) => FactorKind::SE3,
            Element::SO3(_) => FactorKind::SO3,
            Element::SO2(_) => FactorKind::SO2,
            Element::R(_) => FactorKind::R,
        }
    }

    /// Tangent dimension of this element.
    #[inline]
    pub fn dim(&self) -> usize {
        self.kind().dim()
    }

    /// Exponential map of the first `kind.dim()` entries of `tau`.
    #[inline]
    pub fn exp(kind: FactorKind, tau: &[f64]) -> Element {
        match kind {
            FactorKind::SE3 => Element::SE3(SE3::exp_slice(tau)),
            FactorKind::SO3 => Element::SO3(SO3::exp_slice(tau)),
            FactorKind::SO2 => Element::SO2(SO2::exp_slice(tau)),
            FactorKind::R => Element::R(Rn::<1>::exp_slice(tau).0.x),
        }
    }

    /// Right plus `X ⊕ τ = X·Exp(τ)` with `τ` the first `dim()` entries of `tau`.
    #[inline]
    pub fn rplus(&self, tau: &[f64]) -> Element {
        match self {
            Element::SE3(x) => Element::SE3(x.rplus_slice(tau)),
            Element::SO3(x) => Element::SO3(x.rplus_slice(tau)),
            Element::SO2(x) => Element::SO2(x.rplus_slice(tau)),
            Element::R(x) => Element::R(r1(*x).rplus_slice(tau).0.x),
        }
    }

    /// In-place right plus `X ← X·Exp(τ)`.
    #[inline]
    pub fn rplus_mut(&mut self, tau: &[f64]) {
        *self = self.rplus(tau);
    }

    /// Right minus `self ⊖ other = Log(other⁻¹·self)` into `out[..dim()]`.
    ///
    /// A kind mismatch fails a debug assertion; in release builds it writes zeros.
    #[inline]
    pub fn rminus(&self, other: &Element, out: &mut [f64]) {
        match (self, other) {
            (Element::SE3(x), Element::SE3(y)) => x.rminus_slice(y, out),
            (Element::SO3(x), Element::SO3(y)) => x.rminus_slice(y, out),
            (Element::SO2(x), Element::SO2(y)) => x.rminus_slice(y, out),
            (Element::R(x), Element::R(y)) => r1(*x).rminus_slice(&r1(*y), out),
            _ => {
                debug_assert!(
                    false,
                    "Element::rminus: kind mismatch {:?} vs {:?}",
                    self.kind(),
                    other.kind()
                );
                let d = self.dim().min(out.len());
                out[..d].fill(0.0);
            }
        }
    }

    /// Logarithmic map into `out[..dim()]`.
    #[inline]
    pub fn log(&self, out: &mut [f64]) {
        match self {
            Element::SE3(x) => x.log_slice(out),
            Element::SO3(x) => x.log_slice(out),
            Element::SO2(x) => x.log_slice(out),
            Element::R(x) => r1(*x).log_slice(out),
        }
    }

    /// Adjoint matrix (top-left `dim × dim` block; the rest is zero).
    #[inline]
    pub fn adj(&self) -> Mat6 {
        match self {
            Element::SE3(x) => x.adjoint6(),
            Element::SO3(x) => x.adjoint6(),
            Element::SO2(x) => x.adjoint6(),
            Element::R(x) => r1(*x).adjoint6(),
        }
    }
}

/// Right Jacobian `J_r(τ)` of a factor (top-left `dim × dim` block; the rest is zero).
#[inline]
pub fn rjac(kind: FactorKind, tau: &[f64]) -> Mat6 {
    match kind {
        FactorKind::SE3 => SE3::rjac6(tau),
        FactorKind::SO3 => SO3::rjac6(tau),
        FactorKind::SO2 => SO2::rjac6(tau),
        FactorKind::R => Rn::<1>::rjac6(tau),
    }
}

/// Inverse right Jacobian `J_r⁻¹(τ)` of a factor (top-left `dim × dim` block; the rest is zero).
#[inline]
pub fn rjacinv(kind: FactorKind, tau: &[f64]) -> Mat6 {
    match kind {
        FactorKind::SE3 => SE3::rjacinv6(tau),
        FactorKind::SO3 => SO3::rjacinv6(tau),
        FactorKind::SO2 => SO2::rjacinv6(tau),
        FactorKind::R => Rn::<1>::rjacinv6(tau),
    }
}

/// `Ad(Exp(−τ))` of a factor, the state-transition block of the filter's `F` (paper eq. 8).
#[inline]
pub fn adj_exp_neg(kind: FactorKind, tau: &[f64]) -> Mat6 {
    match kind {
        FactorKind::SE3 => SE3::adj_exp_neg6(tau),
        FactorKind::SO3 => SO3::adj_exp_neg6(tau),
        FactorKind::SO2 => SO2::adj_exp_neg6(tau),
        FactorKind::R => Rn::<1>::adj_exp_neg6(tau),
    }
}

/// The layout of a product group: factor kinds, tangent offsets and total dimension.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ProductGroup {
    kinds: Vec<FactorKind>,
    offsets: Vec<usize>,
    dim: usize,
}

impl ProductGroup {
    /// The product of the given factors, in order.
    pub fn new(kinds: &[FactorKind]) -> ProductGroup {
        let mut offsets = Vec::with_capacity(kinds.len());
        let mut dim = 0;
        for k in kinds {
            offsets.push(dim);
            dim += k.dim();
        }
        ProductGroup {
            kinds: kinds.to_vec(),
            offsets,
            dim,
        }
    }

    /// Total tangent dimension `p`.
    #[inline]
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// The factor kinds, in order.
    #[inline]
    pub fn kinds(&self) -> &[FactorKind] {
        &self.kinds
    }

    /// The offset of each factor's tangent in the flat tangent.
    #[inline]
    pub fn offsets(&self) -> &[usize] {
        &self.offsets
    }

    /// The identity element (one [`Element`] per factor).
    pub fn identity(&self) -> Vec<Element> {
        self.kinds.iter().map(|&k| Element::identity(k)).collect()
    }

    /// In-place right plus `x ← x·Exp(τ)`, factor by factor; `tau.len()` must be `dim()`.
    #[inline]
    pub fn rplus(&self, x: &mut [Element], tau: &[f64]) {
        debug_assert_eq!(
            x.len(),
            self.kinds.len(),
            "ProductGroup::rplus: wrong number of factors"
        );
        debug_assert_eq!(
            tau.len(),
            self.dim,
            "ProductGroup::rplus: wrong tangent length"
        );
        for ((xi, &k), &o) in x.iter_mut().zip(&self.kinds).zip(&self.offsets) {
            debug_assert_eq!(xi.kind(), k, "ProductGroup::rplus: factor kind mismatch");
            if let Some(t) = tau.get(o..o + k.dim()) {
                xi.rplus_mut(t);
            }
        }
    }

    /// Right minus `out = x ⊖ y`, factor by factor; `out.len()` must be `dim()`.
    #[inline]
    pub fn rminus(&self, x: &[Element], y: &[Element], out: &mut [f64]) {
        debug_assert_eq!(
            x.len(),
            self.kinds.len(),
            "ProductGroup::rminus: wrong number of factors"
        );
        debug_assert_eq!(
            y.len(),
            self.kinds.len(),
            "ProductGroup::rminus: wrong number of factors"
        );
        debug_assert_eq!(
            out.len(),
            self.dim,
            "ProductGroup::rminus: wrong tangent length"
        );
        for (((xi, yi), &k), &o) in x.iter().zip(y).zip(&self.kinds).zip(&self.offsets) {
            if let Some(t) = out.get_mut(o..o + k.dim()) {
                xi.rminus(yi, t);
            }
        }
    }
}
