//! The 2×2 algebra of the Francis iteration: the shifts (the eigenvalues of the trailing
//! 2×2 block, or LAPACK's exceptional ones), the first column of the shift polynomial
//! that starts the bulge, and the eigenvalues of a deflated 2×2 block,
//!
//! ```text
//!   σ₁, σ₂ = eig ⎡h_{i−1,i−1}  h_{i−1,i}⎤,     v = (H − σ₁I)(H − σ₂I) e_m   (rows m..m+3),
//!                ⎣h_{i,i−1}    h_{i,i}  ⎦
//!   ⎡a b⎤ = ⎡cs −sn⎤ ⎡a' b'⎤ ⎡ cs sn⎤,   c' = 0 (real eigenvalues a', d')  or
//!   ⎣c d⎦   ⎣sn  cs⎦ ⎣c' d'⎦ ⎣−sn cs⎦    a' = d', b'c' < 0 (the pair a' ± j√(−b'c')).
//! ```

/// Exceptional shifts every `EXCEPTIONAL` iterations without deflation.
const EXCEPTIONAL: usize = 10;

/// The two shifts `(rt1r, rt1i, rt2r, rt2i)` of a double-shift step on the window
/// `l..=i` of the matrix with entries `h(r, c)`: the eigenvalues of the trailing 2×2
/// block, or (after `EXCEPTIONAL` steps without deflation) LAPACK's exceptional ones.
pub(super) fn francis_shifts(h: impl Fn(usize, usize) -> f64, l: usize, i: usize, since_deflation: usize) -> [f64; 4] {
    const DAT1: f64 = 0.75;
    const DAT2: f64 = -0.4375;
    let (h11, h12, h21, h22) = if since_deflation % (2 * EXCEPTIONAL) == 0 {
        let s = h(i, i - 1).abs() + h(i - 1, i - 2).abs();
        (DAT1 * s + h(i, i), DAT2 * s, s, DAT1 * s + h(i, i))
    } else if since_deflation % EXCEPTIONAL == 0 {
        let s = h(l + 1, l).abs() + h(l + 2, l + 1).abs();
        (DAT1 * s + h(l, l), DAT2 * s, s, DAT1 * s + h(l, l))
    } else {
        (h(i - 1, i - 1), h(i - 1, i), h(i, i - 1), h(i, i))
    };
    let s = h11.abs() + h12.abs() + h21.abs() + h22.abs();
    if s == 0.0 {
        return [0.0; 4];
    }
    let (h11, h12, h21, h22) = (h11 / s, h12 / s, h21 / s, h22 / s);
    let tr = 0.5 * (h11 + h22);
    let det = (h11 - tr) * (h22 - tr) - h12 * h21;
    let rtdisc = det.abs().sqrt();
    if det >= 0.0 {
        [tr * s, rtdisc * s, tr * s, -rtdisc * s]
    } else {
        // Two real shifts: use the one closer to h22 twice.
        let (a, b) = (tr + rtdisc, tr - rtdisc);
        let r = if (a - h22).abs() <= (b - h22).abs() { a } else { b } * s;
        [r, 0.0, r, 0.0]
    }
}

/// The first column `(H − σ₁I)(H − σ₂I) e_m` (rows `m..m+3`) of the shift polynomial,
/// scaled to unit 1-norm, from the entries `h(r, c)` and the shifts of [`francis_shifts`].
/// The differences `h(m, m) − σ` are formed first (LAPACK `dlahqr`), so shifts close to
/// an eigenvalue cluster do not cancel catastrophically as the expanded `H² − sH + tI` would.
pub(super) fn shift_vector(h: impl Fn(usize, usize) -> f64, m: usize, [rt1r, rt1i, rt2r, rt2i]: [f64; 4]) -> [f64; 3] {
    let h21s = h(m + 1, m);
    let s = (h(m, m) - rt2r).abs() + rt2i.abs() + h21s.abs();
    let h21s = h21s / s;
    let v = [
        h21s * h(m, m + 1) + (h(m, m) - rt1r) * ((h(m, m) - rt2r) / s) - rt1i * (rt2i / s),
        h21s * (h(m, m) + h(m + 1, m + 1) - rt1r - rt2r),
        h21s * h(m + 2, m + 1),
    ];
    let s = v[0].abs() + v[1].abs() + v[2].abs();
    [v[0] / s, v[1] / s, v[2] / s]
}

/// Eigenvalues `[(re₁, im₁), (re₂, im₂)]` of the real 2×2 block `[[a, b], [c, d]]`
/// through its standardised Schur form (LAPACK `dlanv2`): a complex pair has equal
/// real parts and `im₁ = −im₂ > 0`; nearly equal real eigenvalues are not turned
/// into a spurious complex pair.
pub(super) fn standard_2x2(mut a: f64, mut b: f64, mut c: f64, mut d: f64) -> [(f64, f64); 2] {
    const MULTPL: f64 = 4.0;
    let eps = f64::EPSILON;
    if c == 0.0 {
    } else if b == 0.0 {
        std::mem::swap(&mut a, &mut d);
        b = -c;
        c = 0.0;
    } else if a - d == 0.0 && b.signum() != c.signum() {
    } else {
        let temp = a - d;
        let p = 0.5 * temp;
        let bcmax = b.abs().max(c.abs());
        let bcmis = b.abs().min(c.abs()) * b.signum() * c.signum();
        let scale = p.abs().max(bcmax);
        let z = (p / scale) * p + (bcmax / scale) * bcmis;
        if z >= MULTPL * eps {
            // Real eigenvalues.
            let z = p + (scale.sqrt() * z.sqrt()).copysign(p);
            a = d + z;
            d -= (bcmax / z) * bcmis;
            b -= c;
            c = 0.0;
        } else {
            // Complex or nearly equal real eigenvalues: equalise the diagonal.
            let sigma = b + c;
            let tau = sigma.hypot(temp);
            let cs = (0.5 * (1.0 + sigma.abs() / tau)).sqrt();
            let sn = -(p / (tau * cs)) * sigma.signum();
            let (aa, bb) = (a * cs + b * sn, -a * sn + b * cs);
            let (cc, dd) = (c * cs + d * sn, -c * sn + d * cs);
            b = bb * cs + dd * sn;
            c = -aa * sn + cc * cs;
            let mean = 0.5 * ((aa * cs + cc * sn) + (-bb * sn + dd * cs));
            a = mean;
            d = mean;
            if c != 0.0 {
                if b != 0.0 {
                    if b.signum() == c.signum() {
                        // Real eigenvalues after all.
                        let p = (b.abs().sqrt() * c.abs().sqrt()).copysign(c);
                        a = mean + p;
                        d = mean - p;
                        b -= c;
                        c = 0.0;
                    }
                } else {
                    b = -c;
                    c = 0.0;
                }
            }
        }
    }
    if c == 0.0 {
        [(a, 0.0), (d, 0.0)]
    } else {
        let im = b.abs().sqrt() * c.abs().sqrt();
        [(a, im), (d, -im)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_by_two_blocks_in_standard_form() {
        for (a, b, c, d) in [
            (1.0, 2.0, -3.0, 1.0),
            (1.0, 1e-20, 1.0, 1.0),
            (0.0, 1.0, -1.0, 0.0),
            (2.0, 0.0, 5.0, -1.0),
            (1.0, 4.0, 1.0, 1.0),
            (1e8, 1.0, -1e-8, 1e8),
        ] {
            let [(r1, i1), (r2, i2)] = standard_2x2(a, b, c, d);
            let (tr, det) = (a + d, a * d - b * c);
            let (str_, sdet) = (r1 + r2, if i1 == 0.0 { r1 * r2 } else { r1 * r1 + i1 * i1 });
            let scale = a.abs() + b.abs() + c.abs() + d.abs();
            assert!((tr - str_).abs() <= 1e-14 * scale, "trace {a} {b} {c} {d}");
            assert!((det - sdet).abs() <= 1e-13 * scale * scale, "det {a} {b} {c} {d}");
            assert!(i1 == -i2 && (i1 == 0.0 || r1 == r2));
        }
    }
}
