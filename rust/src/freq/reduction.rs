//! Reduction of `(A, B, C)` to upper Hessenberg form by an orthogonal similarity:
//!
//! ```text
//!   H = Qᵀ A Q,  B ← Qᵀ B,  C ← C Q,     Q = P₀ P₁ ⋯ P_{n−3},   P_k = I − τ_k w_k w_kᵀ,
//! ```
//!
//! `P_k` the Householder reflector that zeroes column `k` below the subdiagonal:
//! unblocked (LAPACK `dgehd2`) up to order [`UNBLOCKED_MAX`], faer's blocked reduction
//! beyond.
//!
//! **Block-triangular models** (`reduce`). When the states split into groups that do
//! not feed back into one another (the strongly connected components of the graph with
//! an edge `i → j` where `A_ij ≠ 0`, such as the weights of a generalized plant around a
//! closed loop), a permutation `Π` ordered topologically (Kosaraju) makes
//!
//! ```text
//!   Πᵀ A Π = ⎡ A₁₁  A₁₂  ⋯ ⎤        Q = Π · diag(Q₁, Q₂, …),   Q_kᵀ A_kk Q_k upper Hessenberg,
//!            ⎢  0   A₂₂  ⋯ ⎥
//!            ⎣  0    0   ⋱ ⎦
//! ```
//!
//! block upper triangular, and each diagonal block is reduced on its own, its reflectors
//! applied to the blocks beside and above it and to `B`, `C`. The result is again upper
//! Hessenberg (its subdiagonal is exactly zero between blocks, where the eigenvalue
//! iteration deflates at once) and orthogonally similar to `A`, at `Σ n_k³` instead of
//! `n³` work.

use crate::reflector::{reflect_column, reflect_columns};
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::evd::hessenberg;
use faer::linalg::householder;
use faer::{Conj, Mat, MatRef, Par};

/// `(Qᵀ A Q, Qᵀ B, C Q)` with `Qᵀ A Q` upper Hessenberg and `Q` orthogonal: block by block
/// when `A` is block triangular up to a permutation ([`triangular_blocks`]), else in one
/// piece ([`reduce_dense`]).
pub(super) fn reduce(a: Mat<f64>, b: Mat<f64>, c: Mat<f64>) -> (Mat<f64>, Mat<f64>, Mat<f64>) {
    let Some((order, bounds)) = triangular_blocks(a.as_ref()) else {
        return reduce_dense(a, b, c);
    };
    let (n, m, p) = (a.nrows(), b.ncols(), c.nrows());
    let (mut h, mut bp, mut cp) = (Mat::zeros(n, n), Mat::zeros(n, m), Mat::zeros(p, n));
    for (j, &oj) in order.iter().enumerate() {
        let source = a.col_as_slice(oj);
        h.col_as_slice_mut(j).iter_mut().zip(&order).for_each(|(x, &oi)| *x = source[oi]);
        cp.col_as_slice_mut(j).copy_from_slice(c.col_as_slice(oj));
    }
    for q in 0..m {
        let source = b.col_as_slice(q);
        bp.col_as_slice_mut(q).iter_mut().zip(&order).for_each(|(x, &oi)| *x = source[oi]);
    }
    for window in bounds.windows(2) {
        let (s, e) = (window[0], window[1]);
        let k = e - s;
        if k <= 2 {
            continue; // already Hessenberg
        }
        // The block's reflectors act on its rows to its right (and of B) from the left,
        // and on its columns above it (and of C) from the right.
        let (right, above) = (n - e, s);
        let block = h.as_ref().submatrix(s, s, k, k).to_owned();
        // Column j of `rows`: rows s..e of column e + j of H, then of column j − right of B.
        let row_source = |j: usize| if j < right { (e + j, false) } else { (j - right, true) };
        let mut rows = Mat::zeros(k, right + m);
        for j in 0..right + m {
            let (col, in_b) = row_source(j);
            let source = if in_b { bp.col_as_slice(col) } else { h.col_as_slice(col) };
            rows.col_as_slice_mut(j).copy_from_slice(&source[s..e]);
        }
        // Column j of `cols`: rows 0..s of column s + j of H over column s + j of C.
        let mut cols = Mat::zeros(above + p, k);
        for j in 0..k {
            let target = cols.col_as_slice_mut(j);
            target[..above].copy_from_slice(&h.col_as_slice(s + j)[..above]);
            target[above..].copy_from_slice(cp.col_as_slice(s + j));
        }
        let (block, rows, cols) = reduce_dense(block, rows, cols);
        h.as_mut().submatrix_mut(s, s, k, k).copy_from(&block);
        for j in 0..right + m {
            let (col, in_b) = row_source(j);
            let target = if in_b { bp.col_as_slice_mut(col) } else { h.col_as_slice_mut(col) };
            target[s..e].copy_from_slice(rows.col_as_slice(j));
        }
        for j in 0..k {
            let source = cols.col_as_slice(j);
            h.col_as_slice_mut(s + j)[..above].copy_from_slice(&source[..above]);
            cp.col_as_slice_mut(s + j).copy_from_slice(&source[above..]);
        }
    }
    (h, bp, cp)
}

/// The reduction of an `A` without exploitable structure: unblocked up to
/// [`UNBLOCKED_MAX`], blocked beyond.
fn reduce_dense(a: Mat<f64>, b: Mat<f64>, c: Mat<f64>) -> (Mat<f64>, Mat<f64>, Mat<f64>) {
    if a.nrows() <= UNBLOCKED_MAX {
        reduce_unblocked(a, b, c)
    } else {
        reduce_blocked(a, b, c)
    }
}

/// The strongly connected components of the graph of `A` (an edge `i → j` where
/// `A_ij ≠ 0`, `i ≠ j`) in topological order: `(order, bounds)` with the states
/// `order[bounds[k]..bounds[k + 1]]` (ascending) forming block `k` and `A_ij = 0` whenever
/// `i`'s block comes after `j`'s, so that `A(order, order)` is block upper triangular.
/// `None` when there is a single block. Kosaraju's two depth-first passes over the pattern
/// held as bit sets of rows and columns (each step finds the next unvisited neighbour with
/// a word operation), `O(n²/64)` after the `O(n²)` scan of the entries.
fn triangular_blocks(a: MatRef<'_, f64>) -> Option<(Vec<usize>, Vec<usize>)> {
    let n = a.nrows();
    if n < 2 {
        return None;
    }
    // The pattern as bit sets: `out[i]` the states j with an edge i → j (row i), `into[j]`
    // the states i with an edge i → j (column j), `words` 64-bit words each.
    let words = n.div_ceil(64);
    let (mut out, mut into) = (vec![0u64; n * words], vec![0u64; n * words]);
    for j in 0..n {
        for (i, &x) in a.col(j).iter().enumerate() {
            if i != j && x != 0.0 {
                out[i * words + j / 64] |= 1 << (j % 64);
                into[j * words + i / 64] |= 1 << (i % 64);
            }
        }
    }
    // The first state at or after `from` in `set` and not in `taken` (word by word).
    let first = |set: &[u64], taken: &[u64], from: usize| -> Option<usize> {
        let mut w = from / 64;
        let mut bits = set.get(w)? & !taken[w] & (!0u64 << (from % 64));
        loop {
            if bits != 0 {
                return Some(w * 64 + bits.trailing_zeros() as usize);
            }
            w += 1;
            bits = set.get(w)? & !taken[w];
        }
    };
    let mark = |set: &mut [u64], k: usize| set[k / 64] |= 1 << (k % 64);
    // Pass 1: the states by finishing time of a depth-first search along the edges, each
    // state's successors in ascending order.
    let mut finished = Vec::with_capacity(n);
    let mut seen = vec![0u64; words];
    let mut stack: Vec<(usize, usize)> = Vec::with_capacity(n);
    for root in 0..n {
        if seen[root / 64] >> (root % 64) & 1 == 1 {
            continue;
        }
        mark(&mut seen, root);
        stack.push((root, 0));
        while let Some(&mut (i, ref mut next)) = stack.last_mut() {
            match first(&out[i * words..(i + 1) * words], &seen, *next) {
                Some(j) => {
                    *next = j + 1;
                    mark(&mut seen, j);
                    stack.push((j, 0));
                }
                None => {
                    finished.push(i);
                    stack.pop();
                }
            }
        }
    }
    // Pass 2: along the reversed edges from the latest finisher (each state's predecessors
    // in ascending order); each tree is a component, and they come out sources first
    // (topological order of the condensation).
    let mut assigned = vec![0u64; words];
    let mut components: Vec<Vec<usize>> = Vec::new();
    let mut todo = Vec::with_capacity(n);
    for &root in finished.iter().rev() {
        if assigned[root / 64] >> (root % 64) & 1 == 1 {
            continue;
        }
        let mut members = vec![root];
        mark(&mut assigned, root);
        todo.push(root);
        while let Some(j) = todo.pop() {
            let column = &into[j * words..(j + 1) * words];
            let mut from = 0;
            while let Some(i) = first(column, &assigned, from) {
                mark(&mut assigned, i);
                members.push(i);
                todo.push(i);
                from = i + 1;
            }
        }
        members.sort_unstable();
        components.push(members);
    }
    if components.len() == 1 {
        return None;
    }
    let mut bounds = vec![0];
    let mut order = Vec::with_capacity(n);
    for members in components {
        order.extend(members);
        bounds.push(order.len());
    }
    Some((order, bounds))
}

/// Largest order reduced by [`hessenberg_unblocked`] (faer's blocked reduction, with
/// its block-reflector set-up and scratch allocations, pays off only beyond it).
pub const UNBLOCKED_MAX: usize = 30;

/// Unblocked Householder reduction to upper Hessenberg form (LAPACK `dgehd2`):
/// `H ← Qᵀ H Q`, `B ← Qᵀ B`, `C ← C Q` with `Q = P₀ P₁ ⋯ P_{n−3}`, `P_k = I − τ w wᵀ`
/// the reflector that maps `H(k+1.., k)` onto its first entry.
///
/// `h` (n×n), `b` (n×m) and `c` (p×n) are column-major and contiguous; the entries of
/// `h` below the subdiagonal are set to zero. Each column is scaled by its largest entry
/// before its norm is formed, so neither underflow nor overflow can hide a reflector.
pub fn hessenberg_unblocked(n: usize, h: &mut [f64], b: &mut [f64], m: usize, c: &mut [f64], p: usize) {
    assert!(h.len() == n * n && b.len() == n * m && c.len() == p * n, "shapes");
    let mut v = vec![0.0; n];
    let mut w = vec![0.0; n.max(p)];
    for k in 0..n.saturating_sub(2) {
        let (k1, len) = (k + 1, n - k - 1);
        let x = &mut h[k * n + k1..(k + 1) * n];
        let xmax = x.iter().fold(0.0f64, |acc, t| acc.max(t.abs()));
        if xmax == 0.0 {
            continue;
        }
        let inv = 1.0 / xmax;
        let alpha = x[0] * inv;
        let tail: f64 = x[1..].iter().map(|t| (t * inv) * (t * inv)).sum();
        if tail == 0.0 {
            continue;
        }
        let beta = -(alpha * alpha + tail).sqrt().copysign(alpha);
        let tau = (beta - alpha) / beta;
        let scale = inv / (alpha - beta);
        let v = &mut v[..len];
        v[0] = 1.0;
        for i in 1..len {
            v[i] = x[i] * scale;
        }
        x[0] = beta * xmax;
        x[1..].fill(0.0);
        // Left: H(k+1.., k+1..) and B(k+1.., :), column by column.
        for j in k1..n {
            reflect_column(&mut h[j * n + k1..(j + 1) * n], v, tau);
        }
        for q in 0..m {
            reflect_column(&mut b[q * n + k1..(q + 1) * n], v, tau);
        }
        // Right: columns k+1.. of H (all rows) and of C.
        reflect_columns(h, n, k1, v, tau, &mut w[..n]);
        reflect_columns(c, p, k1, v, tau, &mut w[..p]);
    }
}

/// [`hessenberg_unblocked`] on faer matrices: `(Qᵀ A Q, Qᵀ B, C Q)`, in place.
pub(super) fn reduce_unblocked(mut a: Mat<f64>, mut b: Mat<f64>, mut c: Mat<f64>) -> (Mat<f64>, Mat<f64>, Mat<f64>) {
    let (n, m, p) = (a.nrows(), b.ncols(), c.nrows());
    let mut hs: Vec<f64> = (0..n * n).map(|k| a[(k % n, k / n)]).collect();
    let mut bs: Vec<f64> = (0..n * m).map(|k| b[(k % n, k / n)]).collect();
    let mut cs: Vec<f64> = (0..p * n).map(|k| c[(k % p, k / p)]).collect();
    hessenberg_unblocked(n, &mut hs, &mut bs, m, &mut cs, p);
    for (mat, data) in [(&mut a, &hs), (&mut b, &bs), (&mut c, &cs)] {
        let rows = mat.nrows();
        for j in 0..mat.ncols() {
            for i in 0..rows {
                mat[(i, j)] = data[i + j * rows];
            }
        }
    }
    (a, b, c)
}

/// faer's blocked Householder reduction: `(Qᵀ A Q, Qᵀ B, C Q)`.
pub(super) fn reduce_blocked(a: Mat<f64>, b: Mat<f64>, c: Mat<f64>) -> (Mat<f64>, Mat<f64>, Mat<f64>) {
    let n = a.nrows();
    let (mut h, mut b, mut c) = (a, b, c);
    if n > 2 {
        let par = Par::Seq;
        let bs = faer::linalg::qr::no_pivoting::factor::recommended_block_size::<f64>(n - 1, n - 1);
        let mut factor = Mat::<f64>::zeros(bs, n - 1);
        let req = StackReq::any_of(&[
            hessenberg::hessenberg_in_place_scratch::<f64>(n, bs, par, Default::default()),
            householder::apply_block_householder_sequence_transpose_on_the_left_in_place_scratch::<f64>(
                n - 1,
                bs,
                b.ncols(),
            ),
            householder::apply_block_householder_sequence_on_the_right_in_place_scratch::<f64>(n - 1, bs, c.nrows()),
        ]);
        let mut buf = MemBuffer::new(req);
        let stack = MemStack::new(&mut buf);
        hessenberg::hessenberg_in_place(h.as_mut(), factor.as_mut(), par, stack, Default::default());
        let essentials = h.as_ref().submatrix(1, 0, n - 1, n - 1);
        let m = b.ncols();
        let p = c.nrows();
        householder::apply_block_householder_sequence_transpose_on_the_left_in_place_with_conj(
            essentials,
            factor.as_ref(),
            Conj::No,
            b.as_mut().submatrix_mut(1, 0, n - 1, m),
            par,
            stack,
        );
        householder::apply_block_householder_sequence_on_the_right_in_place_with_conj(
            essentials,
            factor.as_ref(),
            Conj::No,
            c.as_mut().submatrix_mut(0, 1, p, n - 1),
            par,
            stack,
        );
        for j in 0..n {
            for i in j + 2..n {
                h[(i, j)] = 0.0;
            }
        }
    }
    (h, b, c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::freq::HessenbergSystem;
    use crate::testing::{dense_response, random_stable, Rng};
    use faer::c64;

    /// A model of blocks that feed forward only (sizes 1 to 34, in a random state order):
    /// found and reduced block by block, it is Hessenberg with zeros between the blocks,
    /// keeps the Frobenius norms, the response and the eigenvalues of the dense reduction.
    #[test]
    fn block_triangular_models_reduce_block_by_block() {
        let mut rng = Rng(31);
        // Orders past 64 and 128 take several words of the bit sets.
        for sizes in [
            vec![1usize, 1],
            vec![3, 1, 2],
            vec![5, 1, 1, 4, 1],
            vec![34, 1, 2, 1, 3],
            vec![40, 1, 30, 2],
            vec![70, 1, 60],
        ] {
            let n: usize = sizes.iter().sum();
            let (m, p) = (3, 2);
            let [dense, b, c, d] = random_stable(&mut rng, n, m, p, 1e-3);
            // Block upper triangular in the block order, then the states shuffled.
            let mut start = vec![0];
            for s in &sizes {
                start.push(start.last().unwrap() + s);
            }
            let block_of = |i: usize| start.iter().rposition(|&s| s <= i).unwrap();
            let mut shuffle: Vec<usize> = (0..n).collect();
            for i in (1..n).rev() {
                shuffle.swap(i, (rng.uniform() * (i + 1) as f64) as usize % (i + 1));
            }
            let a = Mat::from_fn(n, n, |i, j| {
                let (bi, bj) = (shuffle[i], shuffle[j]);
                if block_of(bi) <= block_of(bj) {
                    dense[(bi, bj)]
                } else {
                    0.0
                }
            });
            let (order, bounds) = triangular_blocks(a.as_ref()).expect("blocks");
            let mut found: Vec<usize> = bounds.windows(2).map(|w| w[1] - w[0]).collect();
            let mut want = sizes.clone();
            found.sort_unstable();
            want.sort_unstable();
            assert_eq!(found, want, "block sizes");
            for i in 0..n {
                for j in 0..n {
                    let block =
                        |x: usize| bounds.iter().rposition(|&s| s <= order.iter().position(|&o| o == x).unwrap());
                    if a[(i, j)] != 0.0 {
                        assert!(block(i) <= block(j), "not block upper triangular at ({i}, {j})");
                    }
                }
            }
            let (h, bh, ch) = reduce(a.clone(), b.clone(), c.clone());
            for j in 0..n {
                for i in j + 2..n {
                    assert_eq!(h[(i, j)], 0.0, "not Hessenberg");
                }
            }
            for &s in &bounds[1..bounds.len() - 1] {
                assert_eq!(h[(s, s - 1)], 0.0, "coupled blocks");
            }
            let rel = |x: &Mat<f64>, y: &Mat<f64>| (x.norm_l2() - y.norm_l2()).abs() / y.norm_l2();
            assert!(rel(&h, &a) <= 1e-13 && rel(&bh, &b) <= 1e-13 && rel(&ch, &c) <= 1e-13);
            let sys = HessenbergSystem::from_hessenberg(h.clone(), bh, ch, d.clone());
            let mut g = Mat::<c64>::zeros(p, m);
            for &w in &[0.0, 0.3, 2.0, 40.0] {
                sys.response_into(w, &mut sys.workspace(), g.as_mut()).unwrap();
                let want = dense_response(&a, &b, &c, &d, w);
                assert!((&g - &want).norm_l2() <= 1e-10 * want.norm_l2(), "ω={w}");
            }
            let eigenvalues = |h: &Mat<f64>| {
                let (mut re, mut im) = (vec![0.0; n], vec![0.0; n]);
                crate::eig::hessenberg_eigenvalues(h.as_ref(), &mut re, &mut im).unwrap();
                let mut z: Vec<(f64, f64)> = re.into_iter().zip(im).collect();
                z.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.total_cmp(&y.1)));
                z
            };
            let (ours, theirs) = (eigenvalues(&h), eigenvalues(&reduce_dense(a.clone(), b.clone(), c.clone()).0));
            let scale = a.norm_l2();
            for (x, y) in ours.iter().zip(&theirs) {
                assert!((x.0 - y.0).hypot(x.1 - y.1) <= 1e-10 * scale, "eigenvalue {x:?} against {y:?}");
            }
        }
        // A dense pattern is one block.
        let [a, ..] = random_stable(&mut rng, 6, 1, 1, 1e-3);
        assert!(triangular_blocks(a.as_ref()).is_none());
    }

    /// The unblocked reduction against faer's blocked one on the same (random and badly
    /// scaled) models: both are Hessenberg similarities with the same frequency response.
    #[test]
    fn unblocked_hessenberg_matches_the_blocked_reduction() {
        let mut rng = Rng(29);
        for &(n, m, p) in &[(1usize, 1usize, 1usize), (2, 3, 1), (3, 1, 2), (7, 4, 4), (16, 2, 5), (30, 4, 4)] {
            for graded in [false, true] {
                let [mut a, mut b, mut c, d] = random_stable(&mut rng, n, m, p, 1e-3);
                if graded {
                    // Rows and columns scaled over ±150 decades (an unbalanced model).
                    let t: Vec<f64> = (0..n).map(|i| 10f64.powi(-150 + (300 * i / n.max(2)) as i32)).collect();
                    a = Mat::from_fn(n, n, |i, j| a[(i, j)] * t[j] / t[i]);
                    b = Mat::from_fn(n, m, |i, j| b[(i, j)] / t[i]);
                    c = Mat::from_fn(p, n, |i, j| c[(i, j)] * t[j]);
                }
                let (hu, bu, cu) = reduce_unblocked(a.clone(), b.clone(), c.clone());
                let (hb, bb, cb) = reduce_blocked(a.clone(), b.clone(), c.clone());
                for j in 0..n {
                    for i in j + 2..n {
                        assert_eq!(hu[(i, j)], 0.0, "n={n}: not Hessenberg");
                    }
                }
                // Orthogonal similarity: the Frobenius norms are kept.
                let rel =
                    |x: &Mat<f64>, y: &Mat<f64>| (x.norm_l2() - y.norm_l2()).abs() / y.norm_l2().max(f64::MIN_POSITIVE);
                assert!(rel(&hu, &a) <= 1e-13 && rel(&bu, &b) <= 1e-13 && rel(&cu, &c) <= 1e-13, "n={n}");
                let (su, sb) = (
                    HessenbergSystem::from_hessenberg(hu, bu, cu, d.clone()),
                    HessenbergSystem::from_hessenberg(hb, bb, cb, d.clone()),
                );
                let (mut gu, mut gb) = (Mat::<c64>::zeros(p, m), Mat::<c64>::zeros(p, m));
                for &w in &[0.0, 0.3, 2.0, 40.0] {
                    su.response_into(w, &mut su.workspace(), gu.as_mut()).unwrap();
                    sb.response_into(w, &mut sb.workspace(), gb.as_mut()).unwrap();
                    let err = (&gu - &gb).norm_l2();
                    if graded {
                        assert!(err.is_finite(), "n={n} ω={w}");
                    } else {
                        let want = dense_response(&a, &b, &c, &d, w);
                        assert!(err <= 1e-10 * want.norm_l2(), "n={n} ω={w}: {err:e}");
                        assert!((&gu - &want).norm_l2() <= 1e-10 * want.norm_l2(), "n={n} ω={w}");
                    }
                }
            }
        }
    }
}
