//! Euler–Bernoulli finite elements of a beam with piezo patches, on any supports.
//!
//! Each element of length `l` (the mesh need not be uniform, see [`mesh`]) has the
//! nodal vector `q_e = [w₁, ψ₁, w₂, ψ₂]` and cubic Hermite shape functions, which give
//!
//! ```text
//!   K_e = EI/l³ ⎡ 12   6l  −12   6l ⎤      M_e = ρA·l/420 ⎡ 156   22l   54   −13l ⎤
//!               ⎢ 6l  4l²  −6l  2l² ⎥                     ⎢ 22l   4l²  13l   −3l² ⎥
//!               ⎢−12  −6l   12  −6l ⎥                     ⎢  54   13l  156   −22l ⎥
//!               ⎣ 6l  2l²  −6l  4l² ⎦                     ⎣−13l  −3l² −22l    4l² ⎦
//! ```
//!
//! **Sections.** A cross-section is a stack of layers `i` (modulus `E_i`, density `ρ_i`,
//! width `b_i`, thickness `t_i`, centroid `z_i` above the host mid-plane): the host
//! `(E, ρ, W, h, 0)` and a patch layer on the top face (`z = (h + t)/2`) and/or the
//! bottom face (`z = −(h + t)/2`). It bends about its neutral axis
//!
//! ```text
//!   z_n = Σ E_i b_i t_i z_i / Σ E_i b_i t_i,
//!   EI  = E W h³/12 + E W h z_n²  +  Σ_patch E_p b (t³/12 + t (z − z_n)²)  =  EI_host + EI_patch,
//!   ρA  = ρ W h  +  Σ_patch ρ_p b t                                        =  ρA_host + ρA_patch.
//! ```
//!
//! With the same layer on both faces `z_n = 0`, and this is the paper's laminate
//! `EI = E W h³/12 + 2 E_p b (h_p³/12 + h_p ((h + h_p)/2)²)`, `ρA = ρ W h + 2 ρ_p b h_p`.
//!
//! **Actuators and sensors.** A layer over element `e` has the lever arm `a = |z − z_n|`.
//! An actuator voltage `V` on it produces the moment couple `E_p d₃₁ b a · V · [0, −1, 0, 1]ᵀ`
//! on the element's rotations. A sensor patch of length `L_p` over elements `e` gives the
//! voltage `V_s = E_p g₃₁ t / L_p · Σ_e a_e (ψ₂ − ψ₁)_e` (charge `E_p d₃₁ b Σ_e a_e (ψ₂ − ψ₁)_e`
//! over the capacitance `ε₃₃ b L_p / t`, `g₃₁ = d₃₁/ε₃₃`). Every patch is taken as poled
//! and wired so that a positive voltage bends the beam to positive curvature (`ψ` growing
//! with `x`) and a positive curvature reads positive, on either face. A `pair` is the
//! paper's sensor on the top face and actuator on the bottom face; an `actuator` (`sensor`)
//! with `side = both` drives (reads in series) both of its layers as one channel.
//! Actuator `k` (column `k` of `F`) is the `k`-th patch with an actuator, in patch order;
//! likewise for the sensors (rows of the sensor map).
//!
//! **Affine parts.** `M = M_host + M_patch` with `M_host ∝ ρ` and `M_patch ∝ ρ_p`, exactly.
//! `K = K_host + K_patch` is linear in `E` and `E_p` separately only where every section is
//! symmetric (`Σ_patch b t z = 0`, so `z_n = 0`): a one-sided patch moves `z_n` with `E/E_p`
//! and then `K` is not affine in them ([`AffineParts::stiffness_affine`]). Where it is, `F`
//! is proportional to `E_p d₃₁` and the sensor map to `E_p g₃₁`.
//!
//! **Supports and DOFs.** Node `i` carries `w_i` and `ψ_i`; a clamped end holds both, a
//! pinned end `w`, a free end none. The free DOFs are numbered in node order (see
//! [`mesh`]); the clamped-free beam of the paper has free DOF `2(i−1)` = `w_i` and
//! `2(i−1)+1` = `ψ_i` for nodes `i = 1..=N`. Global matrices are stored as their lower
//! band (half-bandwidth 3, see [`BandedMatrix`]), so a mesh of 10⁵ elements needs only
//! 8·10⁵ numbers each. [`solve_stiffness`] solves `K x = f` without factoring `K`.

pub mod mesh;
mod solve;

pub use mesh::{Boundary, Layout, Mesh, Patch, Role, Side, Span, Support, BOTTOM, SNAP_TOLERANCE, TOP};
pub use solve::solve_stiffness;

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
}

/// The section of an element split into its host and patch parts (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Laminate {
    /// `EI_host = E W h³/12 + E W h z_n²` and `ρA_host = ρ W h`.
    pub host: Section,
    /// `EI_patch = Σ E_p b (t³/12 + t (z − z_n)²)` and `ρA_patch = Σ ρ_p b t`.
    pub patch: Section,
    /// Neutral-axis height `z_n` above the host mid-plane (m).
    pub neutral_axis: f64,
    /// Lever arm `|z − z_n|` of the layer on the `[top, bottom]` face (0 where there is none).
    pub lever: [f64; 2],
    /// Whether `Σ b t z = 0` over the patch layers, so that `z_n = 0` whatever the moduli.
    pub symmetric: bool,
}

impl Laminate {
    /// The section of the host with the layers `faces = [top, bottom]` on it.
    pub fn new(props: &BeamProperties, faces: [Option<&Patch>; 2]) -> Self {
        let h = props.thickness;
        let centroid = |face: usize, t: f64| if face == TOP { 0.5 * (h + t) } else { -0.5 * (h + t) };
        let host_axial = props.youngs_modulus * props.width * h;
        let (mut first_moment, mut axial, mut geometric, mut geometric_abs) = (0.0, host_axial, 0.0, 0.0);
        for (face, layer) in faces.iter().enumerate() {
            if let Some(p) = layer {
                let z = centroid(face, p.thickness);
                first_moment += props.piezo_youngs_modulus * p.width * p.thickness * z;
                axial += props.piezo_youngs_modulus * p.width * p.thickness;
                geometric += p.width * p.thickness * z;
                geometric_abs += (p.width * p.thickness * z).abs();
            }
        }
        let zn = first_moment / axial;
        let bare = props.bare_section();
        let mut patch = Section { ei: 0.0, rho_a: 0.0 };
        let mut lever = [0.0; 2];
        for (face, layer) in faces.iter().enumerate() {
            if let Some(p) = layer {
                let t = p.thickness;
                let d = centroid(face, t) - zn;
                patch.ei += props.piezo_youngs_modulus * p.width * (t.powi(3) / 12.0 + t * d * d);
                patch.rho_a += props.piezo_density * p.width * t;
                lever[face] = d.abs();
            }
        }
        Laminate {
            host: Section { ei: bare.ei + host_axial * zn * zn, rho_a: bare.rho_a },
            patch,
            neutral_axis: zn,
            lever,
            symmetric: geometric.abs() <= 1e-12 * geometric_abs,
        }
    }

    /// The whole section, host plus patches.
    pub fn total(&self) -> Section {
        Section { ei: self.host.ei + self.patch.ei, rho_a: self.host.rho_a + self.patch.rho_a }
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
    /// The zero matrix of order `n` (the DOFs of a mesh of `elements` elements), reserved
    /// fallibly (see [`mesh::reserve`]).
    fn zeros(n: usize, elements: usize) -> Result<Self> {
        let mut data = mesh::reserve(n.saturating_mul(BAND), elements, "mass and stiffness bands")?;
        data.resize(n * BAND, 0.0);
        Ok(BandedMatrix { n, data })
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

impl BandedMatrix {
    /// Adds the 4×4 element matrix `ke` on the element DOFs `dofs` (held DOFs skipped).
    fn scatter(&mut self, dofs: &[Option<usize>; 4], ke: &Matrix4<f64>) {
        for a in 0..4 {
            let Some(ga) = dofs[a] else { continue };
            for b in 0..=a {
                let Some(gb) = dofs[b] else { continue };
                self.add(ga, gb, ke[(a, b)]);
            }
        }
    }
}

/// The mesh of a layout and the laminate of each of its layer stacks.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// The refined mesh and its DOFs.
    pub mesh: Mesh,
    /// Section of each layer stack of the mesh ([`Mesh::stacks`]).
    pub laminates: Vec<Laminate>,
}

impl Model {
    /// Validates `props` and `layout` and builds the mesh and the sections.
    ///
    /// # Errors
    /// As [`Mesh::new`].
    pub fn new(props: &BeamProperties, layout: &Layout) -> Result<Self> {
        let mesh = Mesh::new(props, layout)?;
        let laminates = mesh
            .stacks
            .iter()
            .map(|faces| Laminate::new(props, faces.map(|p| p.map(|k| &layout.patches[k]))))
            .collect();
        Ok(Model { mesh, laminates })
    }

    /// Section of element `e`.
    pub fn section(&self, e: usize) -> &Laminate {
        &self.laminates[self.mesh.element_stack[e] as usize]
    }

    /// Bending stiffness `EI` of each element.
    pub fn bending_stiffness(&self) -> Vec<f64> {
        self.mesh.element_stack.iter().map(|&k| self.laminates[k as usize].total().ei).collect()
    }

    /// Assembles `(M, K)` from the element sections `section(laminate)`; the element
    /// matrices are computed again only where the section or the length changes.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] naming `n_elements` when the matrices cannot be allocated.
    fn assemble_pair(&self, section: impl Fn(&Laminate) -> Section) -> Result<(BandedMatrix, BandedMatrix)> {
        let elements = self.mesh.n_elements();
        let mut mass = BandedMatrix::zeros(self.mesh.n_dof, elements)?;
        let mut stiffness = BandedMatrix::zeros(self.mesh.n_dof, elements)?;
        let mut cached = None;
        let (mut me, mut ke) = (Matrix4::zeros(), Matrix4::zeros());
        for (e, (&stack, &l)) in self.mesh.element_stack.iter().zip(&self.mesh.lengths).enumerate() {
            if cached != Some((stack, l)) {
                let s = section(&self.laminates[stack as usize]);
                (me, ke) = (element_mass(s, l), element_stiffness(s, l));
                cached = Some((stack, l));
            }
            let dofs = self.mesh.element_dofs(e);
            mass.scatter(&dofs, &me);
            stiffness.scatter(&dofs, &ke);
        }
        Ok((mass, stiffness))
    }

    /// `M x` summed element by element, without assembling `M`.
    pub fn mass_times(&self, x: &[f64]) -> Vec<f64> {
        let mut y = vec![0.0; self.mesh.n_dof];
        for (e, (&stack, &l)) in self.mesh.element_stack.iter().zip(&self.mesh.lengths).enumerate() {
            let me = element_mass(self.laminates[stack as usize].total(), l);
            let dofs = self.mesh.element_dofs(e);
            for (a, da) in dofs.iter().enumerate() {
                let Some(i) = *da else { continue };
                y[i] += dofs.iter().enumerate().filter_map(|(b, db)| db.map(|j| me[(a, b)] * x[j])).sum::<f64>();
            }
        }
        y
    }

    /// The global mass and stiffness matrices `(M, K)`.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] naming `n_elements` when they cannot be allocated.
    pub fn mass_and_stiffness(&self) -> Result<(BandedMatrix, BandedMatrix)> {
        self.assemble_pair(Laminate::total)
    }

    /// Per-volt rotation moments (`faces` = actuator layers) or per-radian sensor
    /// volts (sensor layers) of patch `k`, summed over its elements onto its nodes:
    /// `(free ψ DOF, coefficient)` pairs, zero coefficients left out.
    fn coupling(&self, k: usize, per_lever: f64, faces: &[usize]) -> Vec<(usize, f64)> {
        let (first, end) = self.mesh.spans[k];
        let mut nodal = vec![0.0; end - first + 1];
        for e in first..end {
            let lever: f64 = faces.iter().map(|&f| self.section(e).lever[f]).sum();
            let c = per_lever * lever;
            nodal[e - first] -= c;
            nodal[e - first + 1] += c;
        }
        nodal
            .iter()
            .enumerate()
            .filter(|&(_, &c)| c != 0.0)
            .filter_map(|(i, &c)| self.mesh.dof(first + i, 1).map(|d| (d, c)))
            .collect()
    }
}

/// The assembled model on the free DOFs.
#[derive(Debug, Clone, PartialEq)]
pub struct Assembly {
    /// Number of free DOFs.
    pub n_dof: usize,
    /// Global mass matrix `M`.
    pub mass: BandedMatrix,
    /// Global stiffness matrix `K`.
    pub stiffness: BandedMatrix,
    /// Actuator influence `F` (`n_dof × n_actuators`): generalised force per volt.
    pub actuator: Triplets,
    /// Sensor map (`n_sensors × n_dof`): sensor volts per unit nodal DOF.
    pub sensor: Triplets,
    /// Number of actuator channels (patches with role `pair` or `actuator`).
    pub n_actuators: usize,
    /// Number of sensor channels (patches with role `pair` or `sensor`).
    pub n_sensors: usize,
}

/// Assembles the beam of `layout`: `M`, `K` and the actuator and sensor maps.
///
/// # Errors
/// [`Error::InvalidInput`] as [`Mesh::new`]: non-positive or non-finite properties,
/// zero elements, a patch outside the beam, overlapping or too wide, no free DOF.
pub fn assemble(props: &BeamProperties, layout: &Layout) -> Result<Assembly> {
    let model = Model::new(props, layout)?;
    let (mut actuator, mut sensor) = (Triplets::default(), Triplets::default());
    let (mut n_actuators, mut n_sensors) = (0, 0);
    for (k, patch) in layout.patches.iter().enumerate() {
        if patch.acts() {
            let moment = props.piezo_youngs_modulus * props.piezo_d31 * patch.width;
            for (d, c) in model.coupling(k, moment, patch.actuator_faces()) {
                actuator.push(d, n_actuators, c);
            }
            n_actuators += 1;
        }
        if patch.senses() {
            let (first, end) = model.mesh.spans[k];
            let electrode: f64 = model.mesh.lengths[first..end].iter().sum();
            let gain = props.piezo_youngs_modulus * props.piezo_g31 * patch.thickness;
            for (d, c) in model.coupling(k, gain, patch.sensor_faces()) {
                sensor.push(n_sensors, d, c / electrode);
            }
            n_sensors += 1;
        }
    }
    let (mass, stiffness) = model.mass_and_stiffness()?;
    Ok(Assembly { n_dof: model.mesh.n_dof, mass, stiffness, actuator, sensor, n_actuators, n_sensors })
}

/// `M` and `K` split into the parts that scale with one material constant each.
#[derive(Debug, Clone, PartialEq)]
pub struct AffineParts {
    /// `M_host`, proportional to `ρ`.
    pub mass_host: BandedMatrix,
    /// `M_patch`, proportional to `ρ_p`.
    pub mass_patch: BandedMatrix,
    /// `K_host` (`E W h³/12 + E W h z_n²` per element): proportional to `E` where `stiffness_affine`.
    pub stiffness_host: BandedMatrix,
    /// `K_patch`: proportional to `E_p` where `stiffness_affine`.
    pub stiffness_patch: BandedMatrix,
    /// Whether every section is symmetric, so that `z_n = 0` for any `E`, `E_p`.
    pub stiffness_affine: bool,
}

/// Assembles the host and patch parts of `M` and `K` separately (see the module docs).
///
/// # Errors
/// As [`assemble`].
pub fn assemble_parts(props: &BeamProperties, layout: &Layout) -> Result<AffineParts> {
    let model = Model::new(props, layout)?;
    let (mass_host, stiffness_host) = model.assemble_pair(|s| s.host)?;
    let (mass_patch, stiffness_patch) = model.assemble_pair(|s| s.patch)?;
    Ok(AffineParts {
        mass_host,
        mass_patch,
        stiffness_host,
        stiffness_patch,
        stiffness_affine: model.laminates.iter().all(|s| s.symmetric),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> BeamProperties {
        BeamProperties::paper()
    }

    fn cantilever(n: usize, elements: &[usize]) -> Layout {
        Layout::cantilever(&paper(), n, elements)
    }

    fn interval(start: f64, length: f64, side: Side, role: Role) -> Patch {
        let props = paper();
        Patch {
            span: Span::Interval { start, length },
            side,
            role,
            thickness: props.piezo_thickness,
            width: props.piezo_width,
        }
    }

    fn dense(band: &BandedMatrix) -> faer::Mat<f64> {
        faer::Mat::from_fn(band.n, band.n, |i, j| band.get(i, j))
    }

    fn dot(a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).map(|(x, y)| x * y).sum()
    }

    /// Seeded pseudo-random values in [−0.5, 0.5).
    fn random(count: usize, mut state: u64) -> Vec<f64> {
        (0..count)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            })
            .collect()
    }

    #[test]
    fn paper_actuator_moment_matches_design_value() {
        let asm = assemble(&paper(), &cantilever(4, &[0, 1, 2, 3])).unwrap();
        // E_p d31 b (h + h_p)/2 on the rotations of the patch's ends (DESIGN.md §4).
        let m = asm.actuator.values[0];
        assert!((m - 7.4676e-3).abs() < 1e-7, "{m}");
        assert_eq!((asm.n_actuators, asm.n_sensors), (4, 4));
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
        let asm = assemble(&props, &cantilever(8, &[])).unwrap();
        let nd = asm.n_dof;
        let mut f = faer::Mat::<f64>::zeros(nd, 1);
        f[(nd - 2, 0)] = 1.0;
        let x = faer::linalg::solvers::Solve::solve(&dense(&asm.stiffness).full_piv_lu(), &f);
        let exact = props.length.powi(3) / (3.0 * props.bare_section().ei);
        assert!((x[(nd - 2, 0)] - exact).abs() <= 1e-10 * exact);
    }

    #[test]
    fn stiffness_solve_inverts_the_assembled_stiffness_on_every_support() {
        let props = paper();
        let patches = vec![
            Patch::on_element(0, &props),
            interval(0.1, 0.05, Side::Top, Role::Actuator),
            interval(0.13, 0.1, Side::Bottom, Role::Sensor),
        ];
        for name in [
            "clamped-free",
            "clamped-clamped",
            "clamped-pinned",
            "pinned-pinned",
            "free-clamped",
            "pinned-free",
            "free-free",
        ] {
            let layout = Layout { n_elements: 7, boundary: Boundary::parse(name).unwrap(), patches: patches.clone() };
            let asm = assemble(&props, &layout).unwrap();
            let model = Model::new(&props, &layout).unwrap();
            let rigid = model.mesh.rigid_modes();
            let nd = asm.n_dof;
            let mut x = random(2 * nd, 0x2545_f491_4f6c_dd1d);
            let f = x.clone();
            solve_stiffness(&props, &layout, &mut x, 2).unwrap();
            // The load without its rigid-body part: f − M R (Rᵀ M R)⁻¹ Rᵀ f (R empty: f itself).
            let mut relieved = f.clone();
            if !rigid.is_empty() {
                let mr: Vec<Vec<f64>> = rigid.iter().map(|r| model.mass_times(r)).collect();
                // M r element by element equals the assembled band times r.
                for (r, m) in rigid.iter().zip(&mr) {
                    let banded: Vec<f64> = (0..nd).map(|i| (0..nd).map(|j| asm.mass.get(i, j) * r[j]).sum()).collect();
                    let scale = banded.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
                    assert!(m.iter().zip(&banded).all(|(a, b)| (a - b).abs() <= 1e-14 * scale), "{name}: M r");
                }
                let gram = nalgebra::DMatrix::from_fn(rigid.len(), rigid.len(), |i, j| dot(&rigid[i], &mr[j]));
                let gi = gram.try_inverse().unwrap();
                for c in 0..2 {
                    let column: Vec<f64> = (0..nd).map(|i| f[i * 2 + c]).collect();
                    let coef =
                        &gi * nalgebra::DVector::from_iterator(rigid.len(), rigid.iter().map(|r| dot(r, &column)));
                    for i in 0..nd {
                        relieved[i * 2 + c] -= (0..rigid.len()).map(|j| mr[j][i] * coef[j]).sum::<f64>();
                    }
                    let xc: Vec<f64> = (0..nd).map(|i| x[i * 2 + c]).collect();
                    for m in &mr {
                        assert!(
                            dot(m, &xc).abs() <= 1e-12 * dot(m, m).sqrt() * xc.iter().map(|v| v.abs()).sum::<f64>(),
                            "{name}: not M-orthogonal to R"
                        );
                    }
                }
            }
            for c in 0..2 {
                for i in 0..nd {
                    let kx: f64 = (0..nd).map(|j| asm.stiffness.get(i, j) * x[j * 2 + c]).sum();
                    let scale: f64 = (0..nd).map(|j| (asm.stiffness.get(i, j) * x[j * 2 + c]).abs()).sum();
                    assert!(
                        (kx - relieved[i * 2 + c]).abs() <= 1e-11 * scale,
                        "{name}: row {i} col {c}: {kx} vs {}",
                        relieved[i * 2 + c]
                    );
                }
            }
            assert_eq!(
                rigid.len(),
                match name {
                    "free-free" => 2,
                    "pinned-free" => 1,
                    _ => 0,
                },
                "{name}"
            );
        }
        assert!(solve_stiffness(&props, &cantilever(7, &[]), &mut [0.0; 3], 1).is_err());
    }

    #[test]
    fn a_patch_by_position_on_a_whole_element_is_that_element() {
        let props = paper();
        let by_index = assemble(&props, &cantilever(4, &[1, 3])).unwrap();
        let l = props.length / 4.0;
        let by_position = Layout {
            n_elements: 4,
            boundary: Boundary::CLAMPED_FREE,
            patches: vec![
                interval(l, l, Side::Both, Role::Pair),
                interval(3.0 * l + 1e-12, l - 1e-12, Side::Both, Role::Pair),
            ],
        };
        assert_eq!(assemble(&props, &by_position).unwrap(), by_index);
    }

    #[test]
    fn a_patch_edge_inside_an_element_splits_it() {
        let props = paper();
        let layout = Layout {
            n_elements: 4,
            boundary: Boundary::CLAMPED_FREE,
            patches: vec![interval(0.0, 0.05, Side::Both, Role::Pair)],
        };
        let mesh = Mesh::new(&props, &layout).unwrap();
        assert_eq!(mesh.n_elements(), 5);
        assert_eq!(mesh.positions[1], 0.05);
        assert!((mesh.lengths[0] - 0.05).abs() < 1e-15 && (mesh.lengths[1] - 0.025).abs() < 1e-15);
        assert_eq!(mesh.spans, vec![(0, 1)]);
        assert_eq!(mesh.lengths[2], 0.075);
    }

    #[test]
    fn a_one_sided_patch_shifts_the_neutral_axis() {
        let props = paper();
        let top = interval(0.0, 0.075, Side::Top, Role::Actuator);
        let lam = Laminate::new(&props, [Some(&top), None]);
        let (h, t) = (props.thickness, props.piezo_thickness);
        let (ewh, epbt) = (props.youngs_modulus * props.width * h, props.piezo_youngs_modulus * props.piezo_width * t);
        let zn = epbt * 0.5 * (h + t) / (ewh + epbt);
        assert!((lam.neutral_axis - zn).abs() <= 1e-15 * zn && !lam.symmetric);
        assert!((lam.lever[TOP] - (0.5 * (h + t) - zn)).abs() <= 1e-15);
        // The bending stiffness about z_n is the smallest over all axes (parallel-axis theorem).
        let about = |z: f64| {
            props.youngs_modulus * props.width * (h.powi(3) / 12.0 + h * z * z)
                + props.piezo_youngs_modulus * props.piezo_width * (t.powi(3) / 12.0 + t * (0.5 * (h + t) - z).powi(2))
        };
        let ei = lam.total().ei;
        assert!((ei - about(zn)).abs() <= 1e-12 * ei && ei < about(0.0) && ei < about(2.0 * zn));
        let both = Laminate::new(&props, [Some(&top), Some(&top)]);
        assert!(both.symmetric && both.neutral_axis == 0.0);
    }

    #[test]
    fn parts_add_up_and_flag_asymmetric_sections() {
        let props = paper();
        let mut layout = cantilever(6, &[0, 2]);
        let parts = assemble_parts(&props, &layout).unwrap();
        let asm = assemble(&props, &layout).unwrap();
        assert!(parts.stiffness_affine);
        for (whole, host, patch) in [
            (&asm.mass, &parts.mass_host, &parts.mass_patch),
            (&asm.stiffness, &parts.stiffness_host, &parts.stiffness_patch),
        ] {
            for (i, w) in whole.data.iter().enumerate() {
                assert!((host.data[i] + patch.data[i] - w).abs() <= 1e-15 * w.abs().max(1.0));
            }
        }
        layout.patches.push(interval(0.25, 0.05, Side::Top, Role::Sensor));
        assert!(!assemble_parts(&props, &layout).unwrap().stiffness_affine);
    }

    #[test]
    fn bad_layouts_are_rejected_with_the_field_name() {
        let props = paper();
        let err = assemble(&props, &cantilever(4, &[4])).unwrap_err();
        assert!(err.to_string().starts_with("patches:"), "{err}");
        let err = assemble(&props, &cantilever(4, &[1, 1])).unwrap_err();
        assert!(err.to_string().contains("overlapping"), "{err}");
        let mut bad = props;
        bad.thickness = -1.0;
        let err = assemble(&bad, &cantilever(4, &[])).unwrap_err();
        assert!(err.to_string().starts_with("thickness:"), "{err}");
        assert!(assemble(&props, &cantilever(0, &[])).is_err());
        let with = |patches: Vec<Patch>| Layout { n_elements: 4, boundary: Boundary::CLAMPED_FREE, patches };
        let past_end = interval(0.28, 0.05, Side::Both, Role::Pair);
        let err = assemble(&props, &with(vec![past_end])).unwrap_err().to_string();
        assert!(err.starts_with("patches: patch 0") && err.contains("length"), "{err}");
        let mut wide = interval(0.0, 0.05, Side::Top, Role::Sensor);
        wide.width = 0.05;
        let err = assemble(&props, &with(vec![wide])).unwrap_err().to_string();
        assert!(err.contains("width 0.05 m exceeds"), "{err}");
        let lapped =
            vec![interval(0.0, 0.05, Side::Top, Role::Sensor), interval(0.04, 0.05, Side::Both, Role::Actuator)];
        let err = assemble(&props, &with(lapped)).unwrap_err().to_string();
        assert!(
            err.contains("patch 1 (start 0.04 m, length 0.05 m) overlaps patch 0") && err.contains("top face"),
            "{err}"
        );
        let faces =
            vec![interval(0.0, 0.05, Side::Top, Role::Sensor), interval(0.0, 0.05, Side::Bottom, Role::Actuator)];
        assert!(assemble(&props, &with(faces)).is_ok());
        let one_sided_pair = interval(0.0, 0.05, Side::Top, Role::Pair);
        assert!(assemble(&props, &with(vec![one_sided_pair])).unwrap_err().to_string().contains("side 'both'"));
        let no_dof = Layout { n_elements: 1, boundary: Boundary::parse("clamped-clamped").unwrap(), patches: vec![] };
        assert!(assemble(&props, &no_dof).unwrap_err().to_string().starts_with("n_elements:"));
        // Meshes beyond the address space are refused by name before any allocation
        // (the node positions alone would be 2⁶³ bytes; usize::MAX elements overflow).
        for n_elements in [1usize << 60, usize::MAX] {
            let huge = Layout { n_elements, boundary: Boundary::CLAMPED_FREE, patches: vec![] };
            let err = assemble(&props, &huge).unwrap_err().to_string();
            assert!(err.starts_with("n_elements: a mesh of") && err.contains("bytes"), "{err}");
        }
        assert!(Boundary::parse("clamped").unwrap_err().to_string().starts_with("boundary:"));
        assert!(Boundary::parse("fixed-free").is_err());
    }

    #[test]
    fn actuator_and_sensor_touch_the_patch_rotations() {
        let asm = assemble(&paper(), &cantilever(4, &[0, 2])).unwrap();
        // Patch 0 sits on element 0: only node 1's rotation (free DOF 1) is free.
        assert_eq!(asm.actuator.rows, vec![1, 3, 5]);
        assert_eq!(asm.actuator.cols, vec![0, 1, 1]);
        assert_eq!(asm.sensor.rows, vec![0, 1, 1]);
        // A patch over two elements acts only on its end rotations (the inner ones cancel).
        let props = paper();
        let layout = Layout {
            n_elements: 4,
            boundary: Boundary::parse("pinned-pinned").unwrap(),
            patches: vec![
                interval(0.0, 0.15, Side::Both, Role::Actuator),
                interval(0.15, 0.15, Side::Top, Role::Sensor),
            ],
        };
        let asm = assemble(&props, &layout).unwrap();
        // Pinned node 0 keeps ψ₀ (free DOF 0); node 2's ψ is free DOF 4.
        assert_eq!(asm.actuator.rows, vec![0, 4]);
        assert_eq!((asm.n_actuators, asm.n_sensors), (1, 1));
        assert_eq!(asm.sensor.rows, vec![0, 0]);
    }
}
