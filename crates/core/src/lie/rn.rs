//! Rⁿ as a Lie group under addition, on slices: `x ⊕ τ = x + τ`, `x ⊖ y = x − y`.
//!
//! Jacobians are trivial: `J_r = J_l = I` and `Ad = I`.

/// Right plus in place: `x ← x + τ` (`J_r = I`, `Ad = I`); lengths must match.
#[inline]
pub fn rplus(x: &mut [f64], tau: &[f64]) {
    debug_assert_eq!(x.len(), tau.len(), "rn::rplus: length mismatch");
    for (xi, ti) in x.iter_mut().zip(tau) {
        *xi += *ti;
    }
}

/// Right minus: `out = x − y` (`J_r = I`, `Ad = I`); lengths must match.
#[inline]
pub fn rminus(x: &[f64], y: &[f64], out: &mut [f64]) {
    debug_assert_eq!(x.len(), y.len(), "rn::rminus: length mismatch");
    debug_assert_eq!(x.len(), out.len(), "rn::rminus: output length mismatch");
    for ((o, xi), yi) in out.iter_mut().zip(x).zip(y) {
        *o = *xi - *yi;
    }
}
