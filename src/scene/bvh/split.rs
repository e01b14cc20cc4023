//! Sliver pre-splitting: long thin triangles get several tight boxes instead of one loose one.
//!
//! A triangle lying diagonally to the axes fills only a sliver of its bounding box: the box of a
//! 45° sliver of aspect ratio 2,000 is some 2,000 times the triangle's area, and a face cut into
//! such slivers has boxes that overlap almost entirely, so every ray tests hundreds of them
//! (measured: 12,500 rays/s on such a box against 680,000 on a sphere of three times as many
//! triangles). Splitting a triangle's box along its largest axis, and clipping the triangle to
//! each half, gives two boxes that hug it more closely (Ernst & Greiner, "Early split clipping
//! for bounding volume hierarchies", 2007). The triangle itself is not cut: every piece refers to
//! the whole triangle, so a ray that reaches any piece's box tests the exact triangle, and
//! closest-hit and any-hit stay exactly what they were.
//!
//! obvhs's own pre-split (`BvhBuildParams::pre_split`) splits boxes that are large against the
//! scene's *average* box, which leaves a scene made only of slivers untouched; this splits by a
//! triangle's own waste (box area against triangle area), so ordinary scenes are nearly unchanged.

use bevy::math::Vec3;

/// A triangle whose box has more than this many times its area (the box's half surface area
/// against the triangle's area) is split. A triangle in an axis plane with both legs on the axes
/// scores 2, a well-shaped triangle in general position 2–6: 8 leaves ordinary meshes alone.
pub const SPLIT_WASTE: f32 = 8.0;

/// How a scene's slivers are split.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SliverSplitting {
    /// Box area over triangle area above which a triangle (or piece) is split further.
    pub waste: f32,
    /// Each triangle is split into at most `2^max_levels` pieces.
    pub max_levels: u32,
    /// The pieces of all triangles together are at most this many times the triangle count;
    /// when the scene would need more, every triangle gets fewer levels.
    pub max_references_per_triangle: f32,
    /// Large groups of parallel slivers are traced in a frame aligned with them, as parts of
    /// the mesh of their own (see [`super::oriented`]); splitting applies to the rest.
    pub oriented_parts: bool,
}

impl SliverSplitting {
    /// No splitting: one box per triangle.
    pub const OFF: Self = Self {
        waste: f32::INFINITY,
        max_levels: 0,
        max_references_per_triangle: 1.0,
        oriented_parts: false,
    };
}

impl Default for SliverSplitting {
    /// Up to 256 pieces per sliver, at most 8 boxes per triangle over the whole scene, and
    /// oriented parts for large groups of parallel slivers. Measured by
    /// `benches/ray_query.rs` on a 113k-triangle box made only of slivers: a budget of 4 boxes per
    /// triangle traced it 3.6× faster than one box, 8 about 6×, 16 8×, each doubling the memory
    /// of such a scene; ordinary scenes have next to no slivers and stay at one box.
    fn default() -> Self {
        Self {
            waste: SPLIT_WASTE,
            max_levels: 8,
            max_references_per_triangle: 8.0,
            oriented_parts: true,
        }
    }
}

/// An axis-aligned box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Bounds {
    pub min: Vec3,
    pub max: Vec3,
}

impl Bounds {
    pub const EMPTY: Self = Self {
        min: Vec3::splat(f32::INFINITY),
        max: Vec3::splat(f32::NEG_INFINITY),
    };

    pub fn of_points(points: &[Vec3]) -> Self {
        points.iter().fold(Self::EMPTY, |b, &p| b.with_point(p))
    }

    pub fn with_point(self, p: Vec3) -> Self {
        Self {
            min: self.min.min(p),
            max: self.max.max(p),
        }
    }

    pub fn union(self, other: Self) -> Self {
        Self {
            min: self.min.min(other.min),
            max: self.max.max(other.max),
        }
    }

    pub fn intersection(self, other: Self) -> Self {
        Self {
            min: self.min.max(other.min),
            max: self.max.min(other.max),
        }
    }

    pub fn extent(self) -> Vec3 {
        (self.max - self.min).max(Vec3::ZERO)
    }

    pub fn centroid(self) -> Vec3 {
        (self.min + self.max) * 0.5
    }

    /// Half the surface area: what the surface-area heuristic weighs children by.
    pub fn half_area(self) -> f32 {
        let e = self.extent();
        e.x * e.y + e.y * e.z + e.z * e.x
    }

    pub fn largest_axis(self) -> usize {
        let e = self.extent();
        if e.x >= e.y && e.x >= e.z {
            0
        } else if e.y >= e.z {
            1
        } else {
            2
        }
    }
}

/// What the tree is built over: boxes, each referring to one triangle (several boxes may refer
/// to the same triangle after splitting).
#[derive(Clone, Debug, Default)]
pub(crate) struct References {
    /// The box of each reference.
    pub bounds: Vec<Bounds>,
    /// The triangle each reference belongs to (an index into the builder's triangle list).
    pub triangle: Vec<u32>,
}

/// Boxes for `triangles`: one per triangle, or several for slivers, as `splitting` says.
pub(crate) fn references(triangles: &[[Vec3; 3]], splitting: SliverSplitting) -> References {
    let mut splitter = Splitter::new(triangles.len(), splitting);
    splitter.count(triangles, 0..triangles.len());
    let mut refs = splitter.references();
    splitter.emit(triangles, 0..triangles.len(), &mut refs);
    refs
}

/// [`references`] in two passes over the triangles that can each be done in ranges (the web's
/// sliced build): counting every triangle's pieces at each level cap, then, with the cap the
/// budget allows, emitting the boxes.
pub(crate) struct Splitter {
    splitting: SliverSplitting,
    levels: usize,
    /// Pieces of the triangles counted so far, under each cap `0..=levels`.
    pieces_at_cap: Vec<u64>,
    is_sliver: Vec<bool>,
    /// The cap, once every triangle is counted.
    cap: usize,
}

impl Splitter {
    pub(crate) fn new(triangles: usize, splitting: SliverSplitting) -> Self {
        let levels = splitting.max_levels.min(16) as usize;
        Self {
            splitting,
            levels,
            pieces_at_cap: vec![0; levels + 1],
            is_sliver: vec![false; triangles],
            cap: 0,
        }
    }

    /// Counts the pieces of `triangles[range]`.
    pub(crate) fn count(&mut self, triangles: &[[Vec3; 3]], range: std::ops::Range<usize>) {
        let (levels, waste) = (self.levels, self.splitting.waste);
        for i in range {
            let piece = Piece::of_triangle(&triangles[i]);
            if levels == 0 || piece.waste() <= waste {
                self.pieces_at_cap.iter_mut().for_each(|c| *c += 1);
            } else {
                self.is_sliver[i] = true;
                count_pieces(&piece, 0, levels, waste, &mut self.pieces_at_cap);
            }
        }
    }

    /// Once every triangle is counted: chooses the cap that fits the budget and returns the
    /// (empty) references sized for it.
    pub(crate) fn references(&mut self) -> References {
        let n = self.is_sliver.len();
        let budget = (self.splitting.max_references_per_triangle.max(1.0) as f64 * n as f64) as u64;
        self.cap = (0..=self.levels)
            .rev()
            .find(|&cap| self.pieces_at_cap[cap] <= budget)
            .unwrap_or(0);
        let pieces = self.pieces_at_cap[self.cap] as usize;
        References {
            bounds: Vec::with_capacity(pieces),
            triangle: Vec::with_capacity(pieces),
        }
    }

    /// Emits the boxes of `triangles[range]` into `refs` (ranges in order, after
    /// [`Self::references`]).
    pub(crate) fn emit(
        &self,
        triangles: &[[Vec3; 3]],
        range: std::ops::Range<usize>,
        refs: &mut References,
    ) {
        for i in range {
            let tri = &triangles[i];
            let whole = Bounds::of_points(tri);
            if !self.is_sliver[i] || self.cap == 0 {
                refs.bounds.push(whole);
                refs.triangle.push(i as u32);
                continue;
            }
            // Pieces are padded by a few ulps of the triangle's size so rounding in the clipped
            // vertices cannot leave a sliver of the triangle outside every piece's box, and kept
            // inside the triangle's own box, which is exact.
            let pad = whole.extent().max_element() * 4.0 * f32::EPSILON;
            emit_pieces(
                &Piece::of_triangle(tri),
                0,
                self.cap,
                self.splitting.waste,
                &mut |b| {
                    let padded = Bounds {
                        min: b.min - pad,
                        max: b.max + pad,
                    };
                    refs.bounds.push(padded.intersection(whole));
                    refs.triangle.push(i as u32);
                },
            );
        }
    }
}

/// Adds, for every cap `0..=levels`, how many pieces the triangle ends in under that cap.
fn count_pieces(piece: &Piece, level: usize, levels: usize, waste: f32, counts: &mut [u64]) {
    if level == levels || piece.waste() <= waste {
        counts[level..].iter_mut().for_each(|c| *c += 1);
        return;
    }
    counts[level] += 1;
    match piece.split() {
        Some((a, b)) => {
            count_pieces(&a, level + 1, levels, waste, counts);
            count_pieces(&b, level + 1, levels, waste, counts);
        }
        None => counts[level + 1..].iter_mut().for_each(|c| *c += 1),
    }
}

fn emit_pieces(piece: &Piece, level: usize, cap: usize, waste: f32, out: &mut impl FnMut(Bounds)) {
    if level == cap || piece.waste() <= waste {
        return out(piece.bounds);
    }
    match piece.split() {
        Some((a, b)) => {
            emit_pieces(&a, level + 1, cap, waste, out);
            emit_pieces(&b, level + 1, cap, waste, out);
        }
        None => out(piece.bounds),
    }
}

/// A triangle's box's half surface area over its area (infinite for no area): how much of its
/// box it leaves empty. Above [`SPLIT_WASTE`] it is a sliver.
pub(crate) fn waste(tri: &[Vec3; 3]) -> f32 {
    Piece::of_triangle(tri).waste()
}

/// Most vertices a triangle clipped by a box can have (3 + one per clipping plane).
const MAX_PIECE_VERTICES: usize = 9;

/// A triangle clipped to a box: a convex polygon and its box.
struct Piece {
    vertices: [Vec3; MAX_PIECE_VERTICES],
    count: usize,
    bounds: Bounds,
}

impl Piece {
    fn of_triangle(tri: &[Vec3; 3]) -> Self {
        let mut vertices = [Vec3::ZERO; MAX_PIECE_VERTICES];
        vertices[..3].copy_from_slice(tri);
        Self {
            vertices,
            count: 3,
            bounds: Bounds::of_points(tri),
        }
    }

    fn area(&self) -> f32 {
        let v = &self.vertices[..self.count];
        let mut sum = Vec3::ZERO;
        for i in 1..self.count.saturating_sub(1) {
            sum += (v[i] - v[0]).cross(v[i + 1] - v[0]);
        }
        0.5 * sum.length()
    }

    /// The box's half surface area over the piece's area (infinite for a piece of no area).
    fn waste(&self) -> f32 {
        let area = self.area();
        if area > 0.0 {
            self.bounds.half_area() / area
        } else {
            f32::INFINITY
        }
    }

    /// Halves the box along its largest axis and clips the polygon to each half; `None` when a
    /// half would be empty (nothing left to gain).
    fn split(&self) -> Option<(Self, Self)> {
        let axis = self.bounds.largest_axis();
        let at = self.bounds.centroid()[axis];
        let mut below = Self::empty();
        let mut above = Self::empty();
        let v = &self.vertices[..self.count];
        for i in 0..self.count {
            let (p, q) = (v[i], v[(i + 1) % self.count]);
            let (dp, dq) = (p[axis] - at, q[axis] - at);
            if dp <= 0.0 {
                below.push(p);
            }
            if dp >= 0.0 {
                above.push(p);
            }
            if (dp < 0.0 && dq > 0.0) || (dp > 0.0 && dq < 0.0) {
                let mut x = p + (q - p) * (dp / (dp - dq));
                x[axis] = at;
                below.push(x);
                above.push(x);
            }
        }
        if below.count < 3 || above.count < 3 {
            return None;
        }
        let mut below_box = self.bounds;
        below_box.max[axis] = at;
        let mut above_box = self.bounds;
        above_box.min[axis] = at;
        below.bounds = Bounds::of_points(&below.vertices[..below.count]).intersection(below_box);
        above.bounds = Bounds::of_points(&above.vertices[..above.count]).intersection(above_box);
        Some((below, above))
    }

    fn empty() -> Self {
        Self {
            vertices: [Vec3::ZERO; MAX_PIECE_VERTICES],
            count: 0,
            bounds: Bounds::EMPTY,
        }
    }

    fn push(&mut self, p: Vec3) {
        // A convex polygon clipped by a plane gains at most one vertex; past the bound (only
        // possible through rounding) the extra vertex is dropped, and the padded box covers it.
        if self.count < MAX_PIECE_VERTICES {
            self.vertices[self.count] = p;
            self.count += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn diagonal_sliver(aspect: f32) -> [Vec3; 3] {
        // Along the diagonal of the unit square, width 1/aspect of its length.
        let d = Vec3::new(1.0, 1.0, 0.0).normalize();
        let n = Vec3::new(-d.y, d.x, 0.0) * (std::f32::consts::SQRT_2 / aspect);
        [Vec3::ZERO, Vec3::new(1.0, 1.0, 0.0), n]
    }

    #[test]
    fn well_shaped_triangles_keep_one_box() {
        let tris = [
            [Vec3::ZERO, Vec3::X, Vec3::Y],
            [
                Vec3::ZERO,
                Vec3::new(1.0, 0.2, 0.3),
                Vec3::new(0.1, 1.0, -0.4),
            ],
        ];
        let refs = references(&tris, SliverSplitting::default());
        assert_eq!(refs.triangle, vec![0, 1]);
        assert_eq!(refs.bounds[0], Bounds::of_points(&tris[0]));
    }

    #[test]
    fn slivers_get_tighter_boxes_that_cover_them() {
        let tri = diagonal_sliver(2000.0);
        let splitting = SliverSplitting {
            max_levels: 6,
            max_references_per_triangle: 64.0,
            ..Default::default()
        };
        let refs = references(&[tri], splitting);
        assert_eq!(
            refs.triangle.len(),
            64,
            "a 2000:1 sliver is split into 64 pieces"
        );
        let whole = Bounds::of_points(&tri).half_area();
        let split: f32 = refs.bounds.iter().map(|b| b.half_area()).sum();
        assert!(split < whole / 30.0, "{split} vs {whole}");
        // Every point of the triangle lies in some piece's box.
        for i in 0..=200 {
            for j in 0..=(200 - i) {
                let (u, v) = (i as f32 / 200.0, j as f32 / 200.0);
                let p = tri[0] + (tri[1] - tri[0]) * u + (tri[2] - tri[0]) * v;
                assert!(
                    refs.bounds
                        .iter()
                        .any(|b| p.cmpge(b.min).all() && p.cmple(b.max).all()),
                    "{p} outside every piece"
                );
            }
        }
    }

    #[test]
    fn the_budget_lowers_every_triangles_levels() {
        let tris = vec![diagonal_sliver(2000.0); 10];
        let refs = references(
            &tris,
            SliverSplitting {
                max_references_per_triangle: 10.0,
                ..Default::default()
            },
        );
        assert_eq!(refs.triangle.len(), 80, "three levels: 8 pieces each");
        assert_eq!(references(&tris, SliverSplitting::OFF).triangle.len(), 10);
    }
}
