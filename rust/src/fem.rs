//! Euler–Bernoulli finite elements of a cantilever with embedded piezo patches.
//!
//! Each element of length `l` has the nodal vector `q_e = [w₁, ψ₁, w₂, ψ₂]` and
//! cubic Hermite shape functions, which give
//!
//! ```text
//!   K_e = EI/l³ ⎡ 12   6l  −12   6l ⎤      M_e = ρA·l/420 ⎡ 156   22l   54   −13l ⎤
//!               ⎢ 6l  4l²  −6l  2l² ⎥                     ⎢ 22l   4l²  13l   −3l² ⎥
//!               ⎢−12  −6l   12  −6l ⎥                     ⎢  54   13l  156   −22l ⎥
//!               ⎣ 6l  2l²  −6l  4l² ⎦                     ⎣−13l  −3l² −22l    4l² ⎦
//! ```
//!
//! Where a sensor/actuator pair sits (one patch on each face) the section is the
//! laminate of classical bending theory,
//!
//! ```text
//!   EI = E W h³/12 + 2 E_p b (h_p³/12 + h_p ((h + h_p)/2)²),    ρA = ρ W h + 2 ρ_p b h_p.
//! ```
//!
//! An actuator voltage `V` on the patch over element `e` produces the moment couple
//! `E_p d₃₁ b (h + h_p)/2 · V · [0, −1, 0, 1]ᵀ` on the element's rotations, and the
//! sensor patch gives the voltage `V_s = E_p g₃₁ h_p (h + h_p)/(2 l) · (ψ₂ − ψ₁)`
//! (charge `E_p d₃₁ b z̄ (ψ₂ − ψ₁)` over the capacitance `ε₃₃ b l / h_p`, `g₃₁ = d₃₁/ε₃₃`).
//!
//! Node 0 is clamped, so its two DOFs are removed: free DOF `2(i−1)` is `w` of node
//! `i` and `2(i−1)+1` is `ψ` of node `i`, for nodes `i = 1..=n_elements`.
//! Global matrices are stored as their lower band (half-bandwidth 3, see
//! [`BandedMatrix`]), so a mesh of 10⁵ elements needs only 8·10⁵ numbers each.

use crate::error::{ensure_positive, Error, Result};
use nalgebra::Matrix4;

/// Number of stored diagonals of a global beam matrix (main diagonal plus three below).
pub const BAND: usize = 4;

/// Material and geometry of the host beam and of its piezo patches (SI units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeamProperties {
    /// Beam length `L` (m).
    pub length: f64,
    /// Beam width `W` (m).
    pub width: f64,
    /// Beam thickness `h` (m).
    pub thickness: f64,
    /// Beam density `ρ` (kg/m³).
    pub density: f64,
    /// Beam Young's modulus `E` (N/m²).
    pub youngs_modulus: f64,
    /// Piezoelectric strain constant `d₃₁` (m/V).
    pub piezo_d31: f64,
    /// Piezoelectric voltage constant `g₃₁` (V·m/N), Table 1's "electric constant".
    pub piezo_g31: f64,
    /// Patch Young's modulus `E_p` (N/m²).
    pub piezo_youngs_modulus: f64,
    /// Patch width `b` (m).
    pub piezo_width: f64,
    /// Patch thickness `h_p` (m).
    pub piezo_thickness: f64,
    /// Patch density `ρ_p` (kg/m³).
    pub piezo_density: f64,
}

/// Bending stiffness and mass per unit length of a cross-section.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Section {
    /// Bending stiffness `EI` (N·m²).
    pub ei: f64,
    /// Mass per unit length `ρA` (kg/m).
    pub rho_a: f64,
}

impl BeamProperties {
    /// Table 1 of the paper, with the PZT density assumption of 7600 kg/m³.
    pub fn paper() -> Self {
        BeamProperties {
            length: 0.3,
            width: 0.04,
            thickness: 0.0096,
            density: 1600.0,
            youngs_modulus: 1.5e11,
            piezo_d31: 254e-12,
            piezo_g31: 11.5e-3,
            piezo_youngs_modulus: 1.5e11,
            piezo_width: 0.04,
            piezo_thickness: 0.0002,
            piezo_density: 7600.0,
        }
    }

    /// Checks that every property is finite and strictly positive.
    pub fn validate(&self) -> Result<()> {
        let fields = [
            ("length", self.length),
            ("width", self.width),
            ("thickness", self.thickness),
            ("density", self.density),
            ("youngs_modulus", self.youngs_modulus),
            ("piezo_d31", self.piezo_d31),
            ("piezo_g31", self.piezo_g31),
            ("piezo_youngs_modulus", self.piezo_youngs_modulus),
            ("piezo_width", self.piezo_width),
            ("piezo_thickness", self.piezo_thickness),
            ("piezo_density", self.piezo_density),
        ];
        for (name, value) in fields {
            ensure_positive(name, value)?;
        }
        if self.piezo_width > self.width {
            return Err(Error::input(
                "piezo_width",
                format!("patch width {} exceeds the beam width {}", self.piezo_width, self.width),
            ));
        }
        Ok(())
    }

    /// The bare host-beam section.
    pub fn bare_section(&self) -> Section {
        Section {
            ei: self.youngs_modulus * self.width * self.thickness.powi(3) / 12.0,
            rho_a: self.density * self.width * self.thickness,
        }
    }

    /// Distance from the neutral axis to the mid-plane of a patch, `(h + h_p)/2`.
    pub fn patch_lever_arm(&self) -> f64 {
        0.5 * (self.thickness + self.piezo_thickness)
    }

    /// The laminate section of beam plus a patch on each face.
    pub fn laminate_section(&self) -> Section {
        let bare = self.bare_section();
        let hp = self.piezo_thickness;
        let z = self.patch_lever_arm();
        let patch_ei = self.piezo_youngs_modulus * self.piezo_width * (hp.powi(3) / 12.0 + hp * z * z);
        Section { ei: bare.ei + 2.0 * patch_ei, rho_a: bare.rho_a + 2.0 * self.piezo_density * self.piezo_width * hp }
    }

    /// Moment per volt of one actuator patch, `E_p d₃₁ b (h + h_p)/2` (N·m/V).
    pub fn actuator_moment_per_volt(&self) -> f64 {
        self.piezo_youngs_modulus * self.piezo_d31 * self.piezo_width * self.patch_lever_arm()
    }

    /// Sensor voltage per radian of slope difference over a patch of length `l` (V/rad).
    pub fn sensor_volts_per_radian(&self, patch_length: f64) -> f64 {
        self.piezo_youngs_modulus * self.piezo_g31 * self.piezo_thickness * self.patch_lever_arm() / patch_length
    }
}

/// Element stiffness matrix `K_e` of a Hermite beam element.
pub fn element_stiffness(section: Section, l: f64) -> Matrix4<f64> {
    let c = section.ei / l.powi(3);
    let l2 = l * l;
    #[rustfmt::skip]
    let entries = Matrix4::new(
        12.0, 6.0 * l, -12.0, 6.0 * l,
        6.0 * l, 4.0 * l2, -6.0 * l, 2.0 * l2,
        -12.0, -6.0 * l, 12.0, -6.0 * l,
        6.0 * l, 2.0 * l2, -6.0 * l, 4.0 * l2,
    );
    entries * c
}

/// Consistent element mass matrix `M_e` of a Hermite beam element.
pub fn element_mass(section: Section, l: f64) -> Matrix4<f64> {
    let c = section.rho_a * l / 420.0;
    let l2 = l * l;
    #[rustfmt::skip]
    let entries = Matrix4::new(
        156.0, 22.0 * l, 54.0, -13.0 * l,
        22.0 * l, 4.0 * l2, 13.0 * l, -3.0 * l2,
        54.0, 13.0 * l, 156.0, -22.0 * l,
        -13.0 * l, -3.0 * l2, -22.0 * l, 4.0 * l2,
    );
    entries * c
}

/// A symmetric matrix stored by its lower band: `data[j·BAND + k] = A[j + k, j]`.
#[derive(Debug, Clone, PartialEq)]
pub struct BandedMatrix {
    /// Order of the matrix.
    pub n: usize,
    /// The band, `n × BAND`, row-major (entries past the matrix end are zero).
    pub data: Vec<f64>,
}

impl BandedMatrix {
    fn zeros(n: usize) -> Self {
        BandedMatrix { n, data: vec![0.0; n * BAND] }
    }

    /// Adds `value` to `A[i, j]` (and, by symmetry, `A[j, i]`); requires `|i − j| < BAND`.
    fn add(&mut self, i: usize, j: usize, value: f64) {
        let (hi, lo) = if i >= j { (i, j) } else { (j, i) };
        self.data[lo * BAND + (hi - lo)] += value;
    }

    /// Entry `A[i, j]`.
    pub fn get(&self, i: usize, j: usize) -> f64 {
        let (hi, lo) = if i >= j { (i, j) } else { (j, i) };
        if hi - lo >= BAND {
            0.0
        } else {
            self.data[lo * BAND + (hi - lo)]
        }
    }
}

/// A sparse coupling matrix given by its nonzero entries `(row, column, value)`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Triplets {
    /// Row indices.
    pub rows: Vec<usize>,
    /// Column indices.
    pub cols: Vec<usize>,
    /// Values.
    pub values: Vec<f64>,
}

impl Triplets {
    fn push(&mut self, row: usize, col: usize, value: f64) {
        self.rows.push(row);
        self.cols.push(col);
        self.values.push(value);
    }
}

/// The assembled model on the free DOFs (clamp removed).
#[derive(Debug, Clone, PartialEq)]
pub struct Assembly {
    /// Number of free DOFs, `2·n_elements`.
    pub n_dof: usize,
    /// Global mass matrix `M`.
    pub mass: BandedMatrix,
    /// Global stiffness matrix `K`.
    pub stiffness: BandedMatrix,
    /// Actuator influence `F` (`n_dof × n_patches`): generalised force per volt.
    pub actuator: Triplets,
    /// Sensor map (`n_patches × n_dof`): sensor volts per unit nodal DOF.
    pub sensor: Triplets,
}

/// Free-DOF index of the rotation of node `node`, or `None` at the clamp.
fn rotation_dof(node: usize) -> Option<usize> {
    (node > 0).then(|| 2 * node - 1)
}

/// Checks the properties, the element count and the patch layout; returns which
/// elements carry a patch.
fn validate_layout(props: &BeamProperties, n_elements: usize, patches: &[usize]) -> Result<Vec<bool>> {
    props.validate()?;
    if n_elements == 0 {
        return Err(Error::input("n_elements", "must be at least 1"));
    }
    let mut has_patch = vec![false; n_elements];
    for &e in patches {
        if e >= n_elements {
            return Err(Error::input("patches", format!("element index {e} is outside the beam (0..{n_elements})")));
        }
        if has_patch[e] {
            return Err(Error::input("patches", format!("element {e} carries two overlapping patches")));
        }
        has_patch[e] = true;
    }
    Ok(has_patch)
}

/// Assembles the cantilever of `n_elements` equal elements with a sensor/actuator
/// pair on each element listed in `patches` (in that order: patch `k` is actuator
/// and sensor number `k`).
///
/// # Errors
/// [`Error::InvalidInput`] for non-positive or non-finite properties, zero
/// elements, a patch index outside `0..n_elements` or the same element twice.
pub fn assemble(props: &BeamProperties, n_elements: usize, patches: &[usize]) -> Result<Assembly> {
    let has_patch = validate_layout(props, n_elements, patches)?;
    let l = props.length / n_elements as f64;
    let n_dof = 2 * n_elements;
    let bare = props.bare_section();
    let laminate = props.laminate_section();
    let (k_bare, m_bare) = (element_stiffness(bare, l), element_mass(bare, l));
    let (k_lam, m_lam) = (element_stiffness(laminate, l), element_mass(laminate, l));

    let mut mass = BandedMatrix::zeros(n_dof);
    let mut stiffness = BandedMatrix::zeros(n_dof);
    for (e, &patched) in has_patch.iter().enumerate() {
        let (ke, me) = if patched { (&k_lam, &m_lam) } else { (&k_bare, &m_bare) };
        // Global DOF 2e + a of the element; free index is that minus the 2 clamped DOFs.
        for a in 0..4 {
            let Some(ga) = (2 * e + a).checked_sub(2) else { continue };
            for b in 0..=a {
                let Some(gb) = (2 * e + b).checked_sub(2) else { continue };
                stiffness.add(ga, gb, ke[(a, b)]);
                mass.add(ga, gb, me[(a, b)]);
            }
        }
    }

    let moment = props.actuator_moment_per_volt();
    let gain = props.sensor_volts_per_radian(l);
    let mut actuator = Triplets::default();
    let mut sensor = Triplets::default();
    for (k, &e) in patches.iter().enumerate() {
        if let Some(d) = rotation_dof(e) {
            actuator.push(d, k, -moment);
            sensor.push(k, d, -gain);
        }
        let d = 2 * e + 1; // rotation of node e + 1, never the clamp
        actuator.push(d, k, moment);
        sensor.push(k, d, gain);
    }
    Ok(Assembly { n_dof, mass, stiffness, actuator, sensor })
}

/// Solves `K x = f` for each column of `rhs` (row-major `n_dof × n_rhs`, overwritten by `x`).
///
/// The assembled `K` of a fine mesh is too ill-conditioned to factor (`κ(K) ~ n³`,
/// so at 10⁵ elements a banded Cholesky keeps no correct digit). Instead this uses
/// the exact factorisation of the clamped beam in deformation modes,
///
/// ```text
///   K = Gᵀ W G,   θ_e = [ψ₁ − (w₂ − w₁)/l,  ψ₂ − (w₂ − w₁)/l]ᵀ = G_e q_e,   W_e = EI_e/l [4 2; 2 4],
/// ```
///
/// where `G` is square and block lower-bidiagonal. `Gᵀ z = f` is the equilibrium of
/// the element end moments swept from the tip, `W⁻¹` the element flexibilities and
/// `G x = W⁻¹ z` the integration of the rotations from the clamp: three O(n) sweeps
/// whose rounding errors stay at the level of the solution itself.
///
/// # Errors
/// As [`assemble`], plus a `rhs` whose length is not a multiple of `n_dof`.
pub fn solve_stiffness(props: &BeamProperties, n_elements: usize, patches: &[usize], rhs: &mut [f64]) -> Result<()> {
    let has_patch = validate_layout(props, n_elements, patches)?;
    let n_dof = 2 * n_elements;
    if rhs.len() % n_dof != 0 {
        return Err(Error::input("rhs", format!("{} values do not form columns of length n_dof = {n_dof}", rhs.len())));
    }
    crate::error::ensure_finite("rhs", rhs)?;
    let n_rhs = rhs.len() / n_dof;
    let l = props.length / n_elements as f64;
    let (bare, laminate) = (props.bare_section().ei, props.laminate_section().ei);
    let ei: Vec<f64> = has_patch.iter().map(|&p| if p { laminate } else { bare }).collect();
    let at = |node: usize, k: usize, c: usize| (2 * (node - 1) + k) * n_rhs + c;
    let mut z = vec![0.0; 2 * n_elements];
    for c in 0..n_rhs {
        // Gᵀ z = f, from the tip: D_ᵀ z_{j−1} = f_j − E_ᵀ z_j with
        // D = [−1/l 0; −1/l 1] (node e+1 of element e), E = [1/l 1; 1/l 0] (node e).
        for j in (1..=n_elements).rev() {
            let (mut fw, mut fpsi) = (rhs[at(j, 0, c)], rhs[at(j, 1, c)]);
            if j < n_elements {
                let (za, zb) = (z[2 * j], z[2 * j + 1]);
                fw -= (za + zb) / l;
                fpsi -= za;
            }
            // z_{j−1} = D⁻ᵀ [fw; fpsi],  D⁻ᵀ = [−l −1; 0 1].
            z[2 * (j - 1)] = -l * fw - fpsi;
            z[2 * (j - 1) + 1] = fpsi;
        }
        // m = W⁻¹ z,  W_e⁻¹ = l/(12 EI_e) [4 −2; −2 4]; then G x = m from the clamp:
        // x_{e+1} = D⁻¹ (m_e − E x_e),  D⁻¹ = [−l 0; −1 1].
        let (mut w, mut psi) = (0.0, 0.0);
        for (e, &ei_e) in ei.iter().enumerate() {
            let f = l / (12.0 * ei_e);
            let (za, zb) = (z[2 * e], z[2 * e + 1]);
            let ma = f * (4.0 * za - 2.0 * zb) - (w / l + psi);
            let mb = f * (-2.0 * za + 4.0 * zb) - w / l;
            let (w_next, psi_next) = (-l * ma, -ma + mb);
            w = w_next;
            psi = psi_next;
            rhs[at(e + 1, 0, c)] = w;
            rhs[at(e + 1, 1, c)] = psi;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> BeamProperties {
        BeamProperties::paper()
    }

    #[test]
    fn actuator_moment_matches_design_value() {
        let m = paper().actuator_moment_per_volt();
        assert!((m - 7.4676e-3).abs() < 1e-7, "{m}");
    }

    #[test]
    fn element_matrices_are_symmetric_and_rigid_body_free() {
        let s = paper().bare_section();
        let (k, m) = (element_stiffness(s, 0.1), element_mass(s, 0.1));
        assert!((k - k.transpose()).norm() <= 1e-12 * k.norm());
        assert!((m - m.transpose()).norm() <= 1e-12 * m.norm());
        // Rigid translation and rotation carry no strain energy.
        let translation = nalgebra::Vector4::new(1.0, 0.0, 1.0, 0.0);
        let rotation = nalgebra::Vector4::new(0.0, 1.0, 0.1, 1.0);
        assert!((k * translation).norm() <= 1e-9 * k.norm());
        assert!((k * rotation).norm() <= 1e-9 * k.norm());
        // Total mass is recovered by the translation mode.
        let total = translation.dot(&(m * translation));
        assert!((total - s.rho_a * 0.1).abs() <= 1e-12 * total);
    }

    #[test]
    fn tip_load_gives_pl3_over_3ei() {
        // Dense solve of the 2n system for a tip force P.
        let props = paper();
        let n = 8;
        let asm = assemble(&props, n, &[]).unwrap();
        let nd = asm.n_dof;
        let mut a = faer::Mat::<f64>::zeros(nd, nd);
        for i in 0..nd {
            for j in 0..nd {
                a[(i, j)] = asm.stiffness.get(i, j);
            }
        }
        let mut f = faer::Mat::<f64>::zeros(nd, 1);
        f[(nd - 2, 0)] = 1.0;
        let x = faer::linalg::solvers::Solve::solve(&a.full_piv_lu(), &f);
        let ei = props.bare_section().ei;
        let exact = props.length.powi(3) / (3.0 * ei);
        assert!((x[(nd - 2, 0)] - exact).abs() <= 1e-10 * exact);
    }

    #[test]
    fn flexibility_solve_inverts_the_assembled_stiffness() {
        let props = paper();
        let n = 7;
        let patches = [0, 3, 6];
        let asm = assemble(&props, n, &patches).unwrap();
        let nd = asm.n_dof;
        // Seeded pseudo-random right-hand sides (two columns, row-major).
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        let mut f: Vec<f64> = (0..2 * nd)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            })
            .collect();
        let f0 = f.clone();
        solve_stiffness(&props, n, &patches, &mut f).unwrap();
        for c in 0..2 {
            for i in 0..nd {
                let kx: f64 = (0..nd).map(|j| asm.stiffness.get(i, j) * f[j * 2 + c]).sum();
                let scale: f64 = (0..nd).map(|j| (asm.stiffness.get(i, j) * f[j * 2 + c]).abs()).sum();
                assert!((kx - f0[i * 2 + c]).abs() <= 1e-12 * scale, "row {i} col {c}");
            }
        }
        assert!(solve_stiffness(&props, n, &patches, &mut [0.0; 3]).is_err());
    }

    #[test]
    fn bad_patches_are_rejected_with_the_field_name() {
        let props = paper();
        let err = assemble(&props, 4, &[4]).unwrap_err();
        assert!(err.to_string().starts_with("patches:"), "{err}");
        let err = assemble(&props, 4, &[1, 1]).unwrap_err();
        assert!(err.to_string().contains("overlapping"), "{err}");
        let mut bad = props;
        bad.thickness = -1.0;
        let err = assemble(&bad, 4, &[]).unwrap_err();
        assert!(err.to_string().starts_with("thickness:"), "{err}");
        assert!(assemble(&props, 0, &[]).is_err());
    }

    #[test]
    fn actuator_and_sensor_touch_the_patch_rotations() {
        let asm = assemble(&paper(), 4, &[0, 2]).unwrap();
        // Patch 0 sits on element 0: only node 1's rotation (free DOF 1) is free.
        assert_eq!(asm.actuator.rows, vec![1, 3, 5]);
        assert_eq!(asm.actuator.cols, vec![0, 1, 1]);
        assert_eq!(asm.sensor.rows, vec![0, 1, 1]);
    }
}
