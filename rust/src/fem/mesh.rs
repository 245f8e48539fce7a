//! Supports, patch layouts and the mesh they refine.
//!
//! The mesh starts from `n_elements` equal elements of length `l = L/n_elements`
//! (nodes `x_i = l·i`). A patch given by element index covers one of them; a patch
//! given by position covers `[start, start + length]`, and each of its edges either
//! snaps to a node of the uniform mesh (within [`SNAP_TOLERANCE`]`·L`) or splits the
//! element it falls in. Elements that no edge splits keep the length `l` exactly, so
//! a layout of whole elements gives the uniform mesh bit for bit.
//!
//! Node `i` carries `w_i` and `ψ_i`. A clamped end holds both, a pinned end holds
//! `w`, a free end neither; the free DOFs are numbered in node order (`w` before `ψ`),
//! so a clamped-free beam has free DOF `2(i−1)` = `w_i`, `2(i−1)+1` = `ψ_i`,
//! `i = 1..=N`, and every element couples free DOFs at most three apart.

use super::BeamProperties;
use crate::error::{Error, Result};

/// Patch edges closer than this fraction of the beam length to a node (or to each
/// other) are taken to coincide with it.
pub const SNAP_TOLERANCE: f64 = 1e-9;

/// The face of an element without a patch (so a layout has fewer patches than this).
const NONE: u32 = u32::MAX;

/// The refusal of a mesh of `elements` elements whose `what` needs `bytes`.
fn too_large(elements: usize, what: &str, bytes: f64) -> Error {
    Error::input(
        "n_elements",
        format!("a mesh of {elements} elements is more than can be allocated ({what}: {bytes:.3e} bytes)"),
    )
}

/// An empty vector with room for `len` values of the mesh of `elements` elements,
/// reserved fallibly: a mesh too large for the memory is refused naming `n_elements`
/// (with the bytes it asked for) instead of aborting the process.
pub(crate) fn reserve<T>(len: usize, elements: usize, what: &str) -> Result<Vec<T>> {
    let mut values = Vec::new();
    values
        .try_reserve_exact(len)
        .map_err(|_| too_large(elements, what, len as f64 * std::mem::size_of::<T>() as f64))?;
    Ok(values)
}

/// How one end of the beam is supported.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Support {
    /// `w = 0` and `ψ = 0`.
    Clamped,
    /// `w = 0`.
    Pinned,
    /// Nothing held.
    Free,
}

impl Support {
    fn parse(name: &str) -> Option<Self> {
        match name {
            "clamped" => Some(Support::Clamped),
            "pinned" => Some(Support::Pinned),
            "free" => Some(Support::Free),
            _ => None,
        }
    }

    /// Whether the support holds `[w, ψ]` of its node.
    pub fn holds(self) -> [bool; 2] {
        match self {
            Support::Clamped => [true, true],
            Support::Pinned => [true, false],
            Support::Free => [false, false],
        }
    }
}

/// The supports at `x = 0` and at `x = L`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Boundary {
    /// Support at `x = 0`.
    pub left: Support,
    /// Support at `x = L`.
    pub right: Support,
}

impl Boundary {
    /// The paper's cantilever.
    pub const CLAMPED_FREE: Boundary = Boundary { left: Support::Clamped, right: Support::Free };

    /// Parses `"<left>-<right>"` with each of `clamped`, `pinned`, `free` (e.g. `"pinned-pinned"`).
    ///
    /// # Errors
    /// [`Error::InvalidInput`] naming `boundary` for any other string.
    pub fn parse(name: &str) -> Result<Self> {
        let parsed = name.split_once('-').and_then(|(l, r)| Some((Support::parse(l)?, Support::parse(r)?)));
        match parsed {
            Some((left, right)) => Ok(Boundary { left, right }),
            None => Err(Error::input(
                "boundary",
                format!("must be '<left>-<right>' with each end 'clamped', 'pinned' or 'free', got {name:?}"),
            )),
        }
    }
}

/// Which faces of the host a patch covers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// One layer on each face.
    Both,
    /// The face at `z = +h/2`.
    Top,
    /// The face at `z = −h/2`.
    Bottom,
}

/// Index of the top face in per-face arrays.
pub const TOP: usize = 0;
/// Index of the bottom face in per-face arrays.
pub const BOTTOM: usize = 1;

impl Side {
    /// Parses `"both"`, `"top"` or `"bottom"`.
    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "both" => Some(Side::Both),
            "top" => Some(Side::Top),
            "bottom" => Some(Side::Bottom),
            _ => None,
        }
    }

    /// The faces covered ([`TOP`], [`BOTTOM`]).
    pub fn faces(self) -> &'static [usize] {
        match self {
            Side::Both => &[TOP, BOTTOM],
            Side::Top => &[TOP],
            Side::Bottom => &[BOTTOM],
        }
    }
}

/// What a patch does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Sensor on the top face, actuator on the bottom face (needs [`Side::Both`]).
    Pair,
    /// Every layer of the patch is driven by one voltage.
    Actuator,
    /// Every layer of the patch is read, in series, as one voltage.
    Sensor,
}

impl Role {
    /// Parses `"pair"`, `"actuator"` or `"sensor"`.
    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "pair" => Some(Role::Pair),
            "actuator" => Some(Role::Actuator),
            "sensor" => Some(Role::Sensor),
            _ => None,
        }
    }
}

/// Where a patch lies along the beam.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Span {
    /// Element `e` of the uniform mesh of `n_elements` elements.
    Element(usize),
    /// `[start, start + length]` (m).
    Interval {
        /// Abscissa of the edge nearer the `x = 0` end (m).
        start: f64,
        /// Length along the beam (m).
        length: f64,
    },
}

/// One piezo patch: where, on which faces, as what, and its own size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Patch {
    /// Position along the beam.
    pub span: Span,
    /// Faces covered.
    pub side: Side,
    /// Sensor, actuator or both.
    pub role: Role,
    /// Layer thickness `t` (m).
    pub thickness: f64,
    /// Layer width `b` (m).
    pub width: f64,
}

impl Patch {
    /// The paper's sensor/actuator pair on element `e`, sized by `props`.
    pub fn on_element(e: usize, props: &BeamProperties) -> Self {
        Patch {
            span: Span::Element(e),
            side: Side::Both,
            role: Role::Pair,
            thickness: props.piezo_thickness,
            width: props.piezo_width,
        }
    }

    /// Whether the patch has an actuator channel.
    pub fn acts(&self) -> bool {
        self.role != Role::Sensor
    }

    /// Whether the patch has a sensor channel.
    pub fn senses(&self) -> bool {
        self.role != Role::Actuator
    }

    /// The faces whose layers the actuator voltage drives.
    pub fn actuator_faces(&self) -> &'static [usize] {
        match self.role {
            Role::Pair => &[BOTTOM],
            Role::Actuator => self.side.faces(),
            Role::Sensor => &[],
        }
    }

    /// The faces whose layers make up the sensor.
    pub fn sensor_faces(&self) -> &'static [usize] {
        match self.role {
            Role::Pair => &[TOP],
            Role::Sensor => self.side.faces(),
            Role::Actuator => &[],
        }
    }

    fn describe(&self, index: usize) -> String {
        match self.span {
            Span::Element(e) => format!("patch {index} (element {e})"),
            Span::Interval { start, length } => format!("patch {index} (start {start} m, length {length} m)"),
        }
    }
}

/// Everything that fixes the mesh and the sections besides the material properties.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// Elements of the uniform mesh before refinement.
    pub n_elements: usize,
    /// End supports.
    pub boundary: Boundary,
    /// The patches, in channel order.
    pub patches: Vec<Patch>,
}

impl Layout {
    /// The paper's layout: a clamped-free beam with a sensor/actuator pair on each listed element.
    pub fn cantilever(props: &BeamProperties, n_elements: usize, elements: &[usize]) -> Self {
        let patches = elements.iter().map(|&e| Patch::on_element(e, props)).collect();
        Layout { n_elements, boundary: Boundary::CLAMPED_FREE, patches }
    }
}

/// The refined mesh and its DOF numbering.
#[derive(Debug, Clone, PartialEq)]
pub struct Mesh {
    /// Node abscissae `x_0 = 0 < x_1 < … < x_N` (m).
    pub positions: Vec<f64>,
    /// Element lengths `l_e = x_{e+1} − x_e` (exactly `L/n_elements` where no edge splits).
    pub lengths: Vec<f64>,
    /// Whether the supports hold `[w, ψ]` at `[x = 0, x = L]`.
    pub held: [[bool; 2]; 2],
    /// Number of free DOFs.
    pub n_dof: usize,
    /// The distinct layer stacks: the patch on the `[top, bottom]` face; `stacks[0]` is the bare host.
    pub stacks: Vec<[Option<usize>; 2]>,
    /// Index into `stacks` of each element.
    pub element_stack: Vec<u32>,
    /// The elements `first..end` each patch covers.
    pub spans: Vec<(usize, usize)>,
}

/// A patch edge: a node of the uniform mesh, or a point inside one of its elements.
#[derive(Debug, Clone, Copy)]
enum Edge {
    Node(usize),
    Inside(usize, f64),
}

impl Mesh {
    /// Builds the mesh of `layout`, checking the properties and the layout.
    ///
    /// # Errors
    /// [`Error::InvalidInput`]: bad properties (named by field), no element, a patch
    /// outside the beam, too short, wider than the beam, or overlapping another patch
    /// on a face (named `patches`, with the patch and its field), a layout without
    /// free DOFs (`n_elements`).
    pub fn new(props: &BeamProperties, layout: &Layout) -> Result<Self> {
        props.validate()?;
        let n = layout.n_elements;
        if n == 0 {
            return Err(Error::input("n_elements", "must be at least 1"));
        }
        if layout.patches.len() >= NONE as usize {
            return Err(Error::input("patches", format!("at most {} patches, got {}", NONE - 1, layout.patches.len())));
        }
        let l = props.length / n as f64;
        let tol = SNAP_TOLERANCE * props.length;
        let locate = |x: f64| {
            let k = (x / l).round();
            if (x - k * l).abs() <= tol && k >= 0.0 && k <= n as f64 {
                Edge::Node(k as usize)
            } else {
                Edge::Inside(((x / l).floor().max(0.0) as usize).min(n - 1), x)
            }
        };
        let mut edges = Vec::with_capacity(layout.patches.len());
        for (index, patch) in layout.patches.iter().enumerate() {
            check_patch_size(props, patch, index)?;
            edges.push(match patch.span {
                Span::Element(e) => {
                    if e >= n {
                        return Err(Error::input("patches", format!("element index {e} is outside the beam (0..{n})")));
                    }
                    (Edge::Node(e), Edge::Node(e + 1))
                }
                Span::Interval { start, length } => {
                    check_interval(props, patch, index, start, length, tol)?;
                    (locate(start), locate(start + length))
                }
            });
        }

        // Split points inside the elements of the uniform mesh, by element and abscissa, merged within `tol`.
        let mut inside: Vec<(usize, f64)> = edges
            .iter()
            .flat_map(|&(a, b)| [a, b])
            .filter_map(|edge| match edge {
                Edge::Inside(e, x) => Some((e, x)),
                Edge::Node(_) => None,
            })
            .collect();
        inside.sort_by(|(e, x), (f, y)| e.cmp(f).then(x.total_cmp(y)));
        inside.dedup_by(|later, kept| later.0 == kept.0 && later.1 - kept.1 <= tol);
        // Sizes checked and reserved before any per-element work.
        let Some(nodes) = n.checked_add(inside.len()).and_then(|e| e.checked_add(1)) else {
            return Err(too_large(n, "node positions", 8.0 * (n as f64 + inside.len() as f64 + 1.0)));
        };
        let elements = nodes - 1;
        let mut positions = reserve(nodes, elements, "node positions")?;
        let mut lengths = reserve(elements, elements, "element lengths")?;
        let mut first_node = reserve(n + 1, elements, "nodes of the uniform mesh")?;
        let mut faces = reserve(elements, elements, "element faces")?;
        let mut element_stack = reserve(elements, elements, "element sections")?;
        let mut points = inside.iter().peekable();
        for e in 0..n {
            let start = l * e as f64;
            first_node.push(positions.len());
            positions.push(start);
            let mut previous = start;
            while let Some(&(_, x)) = points.next_if(|&&(pe, _)| pe == e) {
                lengths.push(x - previous);
                positions.push(x);
                previous = x;
            }
            lengths.push(if previous == start { l } else { l * (e + 1) as f64 - previous });
        }
        first_node.push(positions.len());
        positions.push(l * n as f64);

        let node_of = |edge: Edge| match edge {
            Edge::Node(k) => first_node[k],
            Edge::Inside(e, x) => {
                let first = inside.partition_point(|&(pe, _)| pe < e);
                let offset = inside[first..].iter().position(|&(_, p)| (p - x).abs() <= tol).unwrap_or(0);
                first_node[e] + 1 + offset
            }
        };
        // The patch on each face of each element (NONE: bare), then the distinct stacks.
        faces.resize(lengths.len(), [NONE; 2]);
        let mut spans = Vec::with_capacity(edges.len());
        for (index, (&(a, b), patch)) in edges.iter().zip(&layout.patches).enumerate() {
            let (first, end) = (node_of(a), node_of(b));
            if end <= first {
                return Err(Error::input(
                    "patches",
                    format!("{}: length is below the mesh tolerance {tol} m", patch.describe(index)),
                ));
            }
            for element_faces in &mut faces[first..end] {
                for &face in patch.side.faces() {
                    if element_faces[face] != NONE {
                        return Err(overlap_error(layout, element_faces[face] as usize, index, face));
                    }
                    element_faces[face] = index as u32;
                }
            }
            spans.push((first, end));
        }
        let mut stacks = vec![[None, None]];
        let mut known = std::collections::HashMap::from([([NONE; 2], 0u32)]);
        let mut previous = ([NONE; 2], 0u32);
        element_stack.extend(faces.iter().map(|&pair| {
            if pair != previous.0 {
                let next = stacks.len() as u32;
                let index = *known.entry(pair).or_insert(next);
                if index == next {
                    stacks.push(pair.map(|p| (p != NONE).then_some(p as usize)));
                }
                previous = (pair, index);
            }
            previous.1
        }));

        let held = [layout.boundary.left.holds(), layout.boundary.right.holds()];
        let n_dof = 2 * positions.len() - held.iter().flatten().filter(|&&h| h).count();
        if n_dof == 0 {
            return Err(Error::input("n_elements", format!("{n} element(s) between these supports leave no free DOF")));
        }
        Ok(Mesh { positions, lengths, held, n_dof, stacks, element_stack, spans })
    }

    /// Number of elements of the refined mesh.
    pub fn n_elements(&self) -> usize {
        self.lengths.len()
    }

    /// Free-DOF index of `[w, ψ][k]` of `node`, or `None` where a support holds it.
    ///
    /// The free DOFs are numbered in node order, `w` before `ψ`: `2·node + k` less the
    /// held DOFs before it (only the end nodes have any).
    pub fn dof(&self, node: usize, k: usize) -> Option<usize> {
        let last = self.positions.len() - 1;
        if node > 0 && node < last {
            return Some(2 * node + k - self.held[0][0] as usize - self.held[0][1] as usize);
        }
        let end = if node == 0 { Some(0) } else { (node == last).then_some(1) };
        if end.is_some_and(|side| self.held[side][k]) {
            return None;
        }
        let held_before = |side: usize, upto: usize| self.held[side][..upto].iter().filter(|&&h| h).count();
        let before = match end {
            Some(0) => held_before(0, k),
            Some(_) => held_before(0, 2) + held_before(1, k),
            None => held_before(0, 2),
        };
        Some(2 * node + k - before)
    }

    /// Free-DOF indices of element `e`'s `[w₁, ψ₁, w₂, ψ₂]`.
    pub fn element_dofs(&self, e: usize) -> [Option<usize>; 4] {
        if e > 0 && e + 1 < self.lengths.len() {
            let first = 2 * e - self.held[0][0] as usize - self.held[0][1] as usize;
            return [Some(first), Some(first + 1), Some(first + 2), Some(first + 3)];
        }
        [self.dof(e, 0), self.dof(e, 1), self.dof(e + 1, 0), self.dof(e + 1, 1)]
    }

    /// The rigid-body motions the supports allow, on the free DOFs (`0`, `1` or `2` vectors).
    ///
    /// Every rigid motion is `a·t + b·r` with the translation `t` (`w = 1`, `ψ = 0`) and
    /// the rotation `r` (`w = x`, `ψ = 1`); each held DOF imposes one linear condition
    /// on `(a, b)`, and the motions returned span the solutions.
    pub fn rigid_modes(&self) -> Vec<Vec<f64>> {
        // Each held DOF asks `a·t_d + b·r_d = 0`; accumulate the 2×2 normal matrix of these rows.
        let mut normal = [[0.0; 2]; 2];
        for node in [0, self.positions.len() - 1] {
            for k in 0..2 {
                if self.dof(node, k).is_none() {
                    let row = self.rigid_values(node, k);
                    for i in 0..2 {
                        for j in 0..2 {
                            normal[i][j] += row[i] * row[j];
                        }
                    }
                }
            }
        }
        let [[a, b], [_, d]] = normal;
        let coefficients: Vec<[f64; 2]> = if a == 0.0 && d == 0.0 {
            vec![[1.0, 0.0], [0.0, 1.0]]
        } else if (a * d - b * b).abs() <= 1e-12 * (a * d).abs().max(b * b) {
            // Rank one: the null vector of the single condition (the larger row is nonzero).
            if a.abs() >= d.abs() {
                vec![[-b, a]]
            } else {
                vec![[d, -b]]
            }
        } else {
            Vec::new()
        };
        coefficients
            .iter()
            .map(|&[a, b]| {
                let mut mode = vec![0.0; self.n_dof];
                for node in 0..self.positions.len() {
                    for k in 0..2 {
                        if let Some(d) = self.dof(node, k) {
                            let [t, r] = self.rigid_values(node, k);
                            mode[d] = a * t + b * r;
                        }
                    }
                }
                mode
            })
            .collect()
    }

    /// `[t, r]` at DOF `k` of `node`: the translation and the rotation about `x = 0`.
    pub fn rigid_values(&self, node: usize, k: usize) -> [f64; 2] {
        if k == 0 {
            [1.0, self.positions[node]]
        } else {
            [0.0, 1.0]
        }
    }
}

fn check_patch_size(props: &BeamProperties, patch: &Patch, index: usize) -> Result<()> {
    for (field, value) in [("thickness", patch.thickness), ("width", patch.width)] {
        if !(value.is_finite() && value > 0.0) {
            return Err(Error::input(
                "patches",
                format!("{}: {field} must be finite and > 0, got {value}", patch.describe(index)),
            ));
        }
    }
    if patch.width > props.width {
        return Err(Error::input(
            "patches",
            format!("{}: width {} m exceeds the beam width {} m", patch.describe(index), patch.width, props.width),
        ));
    }
    if patch.role == Role::Pair && patch.side != Side::Both {
        return Err(Error::input(
            "patches",
            format!("{}: role 'pair' puts a layer on each face and needs side 'both'", patch.describe(index)),
        ));
    }
    Ok(())
}

fn check_interval(
    props: &BeamProperties,
    patch: &Patch,
    index: usize,
    start: f64,
    length: f64,
    tol: f64,
) -> Result<()> {
    let name = patch.describe(index);
    if !start.is_finite() || start < -tol {
        return Err(Error::input("patches", format!("{name}: start must be a finite abscissa >= 0 m")));
    }
    if !(length.is_finite() && length > 0.0) {
        return Err(Error::input("patches", format!("{name}: length must be finite and > 0")));
    }
    if start + length > props.length + tol {
        return Err(Error::input(
            "patches",
            format!("{name}: length takes it to {} m, past the beam end {} m", start + length, props.length),
        ));
    }
    Ok(())
}

fn overlap_error(layout: &Layout, first: usize, second: usize, face: usize) -> Error {
    let (a, b) = (&layout.patches[first], &layout.patches[second]);
    if let (Span::Element(e), Span::Element(_)) = (a.span, b.span) {
        return Error::input("patches", format!("element {e} carries two overlapping patches"));
    }
    let face = if face == TOP { "top" } else { "bottom" };
    Error::input("patches", format!("{} overlaps {} on the {face} face", b.describe(second), a.describe(first)))
}
