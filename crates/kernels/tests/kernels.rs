//! Every kernel form the CPU runs, forced one by one, against the naive sums on ragged shapes.

use lgekf_kernels::{
    add_columns_times_rows6, add_product_nt, copy_block_transposed, mirror_lower, selected,
    with_kernel, Kernel, Operand,
};

/// A uniform draw in [−0.5, 0.5) from a 64-bit LCG.
fn uniform(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*seed >> 11) as f64) / ((1u64 << 53) as f64) - 0.5
}

/// The forms this CPU runs (the CI CPU has AVX-512F: all three).
fn forms() -> Vec<Kernel> {
    let forms: Vec<Kernel> = Kernel::ALL.into_iter().filter(|k| k.available()).collect();
    eprintln!("kernel forms on this CPU: {forms:?}");
    forms
}

/// A column-major `rows×cols` matrix with leading dimension `ld`, upper triangular (zero for
/// `t < r`) when asked; the padding rows hold NaN so that reading them shows.
fn matrix(seed: &mut u64, ld: usize, rows: usize, cols: usize, upper: bool) -> Vec<f64> {
    let mut m = vec![f64::NAN; ld * cols];
    for t in 0..cols {
        for r in 0..rows {
            m[t * ld + r] = if upper && t < r { 0.0 } else { uniform(seed) };
        }
    }
    m
}

#[test]
fn every_form_of_the_product_matches_the_naive_sums() {
    let mut seed = 7;
    let shapes = [
        (1, 1, 1),
        (3, 5, 2),
        (7, 3, 9),
        (9, 5, 12),
        (13, 7, 9),
        (25, 6, 7),
        (30, 17, 5),
        (34, 34, 34),
        (102, 34, 34),
        (102, 102, 12),
        (49, 49, 33),
    ];
    for kernel in forms() {
        for &(m, n, k) in &shapes {
            for (lower, a_upper, b_upper) in [
                (false, false, false),
                (true, false, false),
                (false, true, false),
                (false, false, true),
                (true, false, true),
            ] {
                let (lda, ldb, ldc) = (m + 3, n + 1, m + 2);
                let kk = if a_upper || b_upper {
                    k.max(m).max(n)
                } else {
                    k
                };
                let a = matrix(&mut seed, lda, m, kk, a_upper);
                let b = matrix(&mut seed, ldb, n, kk, b_upper);
                let c0: Vec<f64> = (0..ldc * n + 1).map(|_| uniform(&mut seed)).collect();
                let mut c = c0.clone();
                let oa = Operand {
                    data: &a,
                    ld: lda,
                    upper: a_upper,
                };
                let ob = Operand {
                    data: &b,
                    ld: ldb,
                    upper: b_upper,
                };
                with_kernel(kernel, || {
                    assert_eq!(selected(), kernel);
                    add_product_nt(&mut c, ldc, m, n, -0.7, oa, ob, kk, lower);
                });
                for j in 0..n {
                    for i in 0..ldc {
                        let at = j * ldc + i;
                        if i >= m {
                            assert_eq!(c[at], c0[at], "{kernel:?} padding row {i} written");
                            continue;
                        }
                        if lower && i < j {
                            continue;
                        }
                        let s: f64 = (0..kk).map(|t| a[t * lda + i] * b[t * ldb + j]).sum();
                        let want = c0[at] - 0.7 * s;
                        assert!(
                            (c[at] - want).abs() < 1e-12,
                            "{kernel:?} {m}×{n}×{kk} lower {lower} upper ({a_upper}, {b_upper}) \
                             at ({i},{j}): {} vs {want}",
                            c[at]
                        );
                    }
                }
                // Above the diagonal tiles, a lower product leaves C alone.
                if lower {
                    for j in 0..n {
                        for i in 0..j.saturating_sub(24) {
                            assert_eq!(c[j * ldc + i], c0[j * ldc + i], "{kernel:?} upper written");
                        }
                    }
                }
                assert_eq!(c[ldc * n], c0[ldc * n], "{kernel:?} past the end");
            }
        }
    }
}

#[test]
fn every_form_of_the_path_product_matches_the_naive_sums() {
    let mut seed = 9;
    for kernel in forms() {
        for n in [1, 2, 5, 8, 13, 24, 31, 34, 102, 105] {
            let ldp = n + 2;
            let p = matrix(&mut seed, ldp, n, n, false);
            let cols: Vec<usize> = (0..n).filter(|c| c % 3 != 1).collect();
            let h: Vec<f64> = (0..6 * cols.len()).map(|_| uniform(&mut seed)).collect();
            let split = 2 * cols.len() / 3;
            let ldu = n + 1;
            let u0: Vec<f64> = (0..6 * ldu).map(|_| uniform(&mut seed)).collect();
            let mut u = u0.clone();
            with_kernel(kernel, || {
                add_columns_times_rows6(&p, ldp, n, &cols, &h, split, &mut u, ldu)
            });
            for e in 0..6 {
                for r in 0..ldu {
                    let at = e * ldu + r;
                    if r == n {
                        assert_eq!(u[at], u0[at], "{kernel:?} padding written");
                        continue;
                    }
                    let s: f64 = cols
                        .iter()
                        .enumerate()
                        .filter(|&(t, _)| e >= 3 || t < split)
                        .map(|(t, &c)| p[c * ldp + r] * h[6 * t + e])
                        .sum();
                    assert!(
                        (u[at] - (u0[at] + s)).abs() < 1e-12,
                        "{kernel:?} n = {n} row {r} column {e}"
                    );
                }
            }
        }
    }
}

#[test]
fn forcing_is_per_thread_and_restored() {
    let outside = selected();
    with_kernel(Kernel::Portable, || {
        assert_eq!(selected(), Kernel::Portable);
        std::thread::spawn(move || assert_eq!(selected(), outside))
            .join()
            .unwrap();
    });
    assert_eq!(selected(), outside);
    for k in Kernel::ALL {
        assert_eq!(Kernel::from_name(k.name()), Some(k));
        if !k.available() {
            assert!(std::panic::catch_unwind(|| with_kernel(k, || ())).is_err());
        }
    }
    assert!(Kernel::best().available());
}

#[test]
#[should_panic(expected = "outside")]
fn a_block_outside_its_slice_is_refused() {
    let a = vec![0.0; 10];
    let mut c = vec![0.0; 16];
    add_product_nt(
        &mut c,
        4,
        4,
        4,
        1.0,
        Operand::new(&a, 4),
        Operand::new(&a, 4),
        3,
        false,
    );
}

#[test]
fn every_form_of_the_mirror_copies_the_lower_triangle() {
    let mut seed = 13;
    for kernel in forms() {
        for n in [1, 2, 3, 4, 5, 8, 11, 13, 34, 102] {
            let ld = n + 3;
            let a0: Vec<f64> = (0..ld * (n + 1)).map(|_| uniform(&mut seed)).collect();
            let mut a = a0.clone();
            with_kernel(kernel, || mirror_lower(&mut a, ld, n));
            for j in 0..=n {
                for i in 0..ld {
                    let want = if i < j && j < n {
                        a0[i * ld + j]
                    } else {
                        a0[j * ld + i]
                    };
                    assert_eq!(a[j * ld + i], want, "{kernel:?} n = {n} ({i}, {j})");
                }
            }
        }
    }
}

#[test]
fn every_form_of_the_block_transpose_matches_the_definition() {
    let mut seed = 19;
    for kernel in forms() {
        for n in [1, 3, 4, 5, 9, 34] {
            let ld = 3 * n + 1;
            let a0: Vec<f64> = (0..ld * 3 * n).map(|_| uniform(&mut seed)).collect();
            let mut a = a0.clone();
            // The predict's use: rows n..3n of columns 0..n onto rows 0..n of columns n..3n.
            with_kernel(kernel, || copy_block_transposed(&mut a, ld, n, 0, 2 * n, n));
            for j in 0..3 * n {
                for i in 0..ld {
                    let want = if i < n && j >= n {
                        a0[i * ld + j]
                    } else {
                        a0[j * ld + i]
                    };
                    assert_eq!(a[j * ld + i], want, "{kernel:?} n = {n} ({i}, {j})");
                }
            }
        }
    }
    let mut a = vec![0.0; 16];
    assert!(
        std::panic::catch_unwind(move || copy_block_transposed(&mut a, 4, 0, 1, 2, 2)).is_err()
    );
}
