//! Oriented parts: slivers that lie along one direction are traced in a frame aligned with them.
//!
//! A long thin triangle lying diagonally to the axes fills a sliver of its box; splitting it
//! ([`super::split`]) gives tighter boxes, but the overlap at a point only falls with the number
//! of pieces, so a mesh made of such slivers (a face cut into diagonal strips, aspect ratio
//! 4,700) stayed 22× slower to trace than a sphere at 8 boxes per triangle. Rotated so that the
//! slivers run along an axis, the same triangles have boxes as thin as they are: measured on that
//! mesh, its three groups of parallel slivers, each in its own frame, traced 20× faster than the
//! split mesh and as fast as a sphere of as many triangles.
//!
//! A mesh whose slivers share a direction (and plane) in large groups is therefore split into
//! *parts*: one in the mesh's own space with every other triangle, and one per group, its
//! triangles rotated into the group's frame. Each part is a BLAS, placed by the mesh's instance
//! transform times the part's rotation, so the traversal is the two-level one, unchanged.
//!
//! **Seams.** Each part is watertight in its own frame, but where triangles of two parts share an
//! edge, the edge is rounded differently in each frame and a ray exactly through it could slip
//! between them. So each oriented part also holds a *seam copy* of every triangle of another part
//! that touches one of its vertices: in that frame the shared edges and vertices are complete and
//! a ray through them hits one side. A copy's box is restricted to its shared vertices' box,
//! padded by [`SEAM_PAD`] of the part's size, so copies cost a ray that is not near a seam
//! nothing; hits on a copy report the original triangle, and copies are never counted as
//! triangles or emitters.

use bevy::{
    math::{Mat3, Vec3},
    platform::collections::HashMap,
};

use super::split::{Bounds, waste};

/// A group of parallel slivers needs at least this many triangles to get its own part (a part
/// costs an instance and a traversal entry).
pub const MIN_PART_TRIANGLES: usize = 1024;

/// At most this many parts per mesh (the mesh's own and the oriented ones).
pub const MAX_PARTS: usize = 8;

/// Slivers whose normals and long edges are within this angle (radians) of a group's are
/// grouped; the group's frame is their mean, and each joins its part only if that frame makes
/// its box tighter by [`KEEP_WASTE_FRACTION`] (a sliver's long edge is not quite its direction:
/// a thin wedge's two long edges differ by about one over its aspect ratio).
const GROUP_ANGLE: f32 = 0.035;

/// A sliver joins an oriented part only if its box there wastes at most this fraction of the
/// area its box wastes in the mesh's frame.
const KEEP_WASTE_FRACTION: f32 = 0.25;

/// A seam copy's box: its shared vertices' box padded by this fraction of the part's size. A ray
/// transformed into a part's frame is off by about 1e-7 of its distance from the part; this
/// covers rays from up to about 1,000 part sizes away exactly through a seam.
pub const SEAM_PAD: f32 = 1e-3;

/// One part of a mesh: the triangles it owns, in its frame, and its seam copies.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Part {
    /// Part frame → mesh space (a rotation; the identity for the mesh's own part).
    pub object_from_part: Mat3,
    /// Mesh triangles the part owns.
    pub own: Vec<u32>,
    /// Triangles of other parts touching this part's vertices, each with the box (in the part's
    /// frame) rays must pass through to need it.
    pub seam: Vec<(u32, Bounds)>,
}

/// `v` with the sign that makes its largest component positive (a line's direction, either way).
fn canonical(v: Vec3) -> Vec3 {
    let a = v.abs();
    let i = if a.x >= a.y && a.x >= a.z {
        0
    } else if a.y >= a.z {
        1
    } else {
        2
    };
    if v[i] < 0.0 { -v } else { v }
}

/// The sliver's plane normal and long direction, canonical, or `None` for no area.
fn sliver_frame(tri: &[Vec3; 3]) -> Option<(Vec3, Vec3)> {
    let n = (tri[1] - tri[0]).cross(tri[2] - tri[0]).try_normalize()?;
    let edges = [tri[1] - tri[0], tri[2] - tri[1], tri[0] - tri[2]];
    let long = edges
        .into_iter()
        .max_by(|a, b| a.length_squared().total_cmp(&b.length_squared()))?;
    let d = (long - n * long.dot(n)).try_normalize()?;
    Some((canonical(n), canonical(d)))
}

/// Mesh → frame: rows along the sliver, across it in its plane, and along its normal.
fn frame_from_object(normal: Vec3, along: Vec3) -> Mat3 {
    let across = normal.cross(along).normalize();
    Mat3::from_cols(along, across, normal).transpose()
}

/// Splits `triangles[traceable]` into parts: the first in the mesh's own frame (possibly with no
/// triangles), then one per large group of parallel slivers, each with its seam copies. `None`
/// when no group is worth a frame of its own (the mesh is one part, as it is).
pub(crate) fn partition(
    triangles: &[[Vec3; 3]],
    traceable: &[u32],
    sliver_waste: f32,
) -> Option<Vec<Part>> {
    // Ordinary meshes leave here after one pass over their triangles: too few slivers.
    let wastes: Vec<f32> = traceable
        .iter()
        .map(|&t| waste(&triangles[t as usize]))
        .collect();
    if wastes.iter().filter(|&&w| w > sliver_waste).count() < MIN_PART_TRIANGLES {
        return None;
    }
    // Group the slivers coarsely by (normal, direction), summing both weighted by waste (the
    // thinnest slivers need the frame most); a few dozen groups at most are tried.
    const MAX_GROUPS: usize = 64;
    let cos = GROUP_ANGLE.cos();
    struct Group {
        normal: Vec3,
        along: Vec3,
        members: Vec<u32>,
    }
    let mut groups: Vec<Group> = Vec::new();
    for (k, &t) in traceable.iter().enumerate() {
        let tri = &triangles[t as usize];
        if wastes[k] <= sliver_waste {
            continue;
        }
        let Some((n, d)) = sliver_frame(tri) else {
            continue;
        };
        let w = wastes[k].min(1e6);
        let found = groups.iter().position(|g| {
            g.normal.normalize().dot(n).abs() >= cos && g.along.normalize().dot(d).abs() >= cos
        });
        match found {
            Some(i) => {
                let g = &mut groups[i];
                g.normal += n * w * g.normal.dot(n).signum();
                g.along += d * w * g.along.dot(d).signum();
                g.members.push(k as u32);
            }
            None if groups.len() < MAX_GROUPS => groups.push(Group {
                normal: n * w,
                along: d * w,
                members: vec![k as u32],
            }),
            None => {}
        }
    }
    groups.retain(|g| g.members.len() >= MIN_PART_TRIANGLES);
    groups.sort_by_key(|g| std::cmp::Reverse(g.members.len()));

    let mut owner = vec![0u8; traceable.len()];
    // The mesh's own part first; its triangles are what no group takes.
    let mut parts = vec![Part {
        object_from_part: Mat3::IDENTITY,
        own: Vec::new(),
        seam: Vec::new(),
    }];
    for group in groups {
        if parts.len() == MAX_PARTS {
            break;
        }
        let normal = group.normal.normalize();
        let along = (group.along - normal * group.along.dot(normal)).normalize();
        if !(normal.is_finite() && along.is_finite()) {
            continue;
        }
        let frame = frame_from_object(normal, along);
        // A sliver joins the part only if the frame makes its box much tighter.
        let members: Vec<u32> = group
            .members
            .into_iter()
            .filter(|&k| {
                let tri = &triangles[traceable[k as usize] as usize];
                waste(&tri.map(|v| frame * v)) < wastes[k as usize] * KEEP_WASTE_FRACTION
            })
            .collect();
        if members.len() < MIN_PART_TRIANGLES {
            continue;
        }
        let index = parts.len() as u8;
        for &k in &members {
            owner[k as usize] = index;
        }
        parts.push(Part {
            object_from_part: frame.transpose(),
            own: members.iter().map(|&k| traceable[k as usize]).collect(),
            seam: Vec::new(),
        });
    }
    if parts.len() == 1 {
        return None;
    }
    parts[0].own = traceable
        .iter()
        .zip(&owner)
        .filter(|(_, o)| **o == 0)
        .map(|(&t, _)| t)
        .collect();

    // Which parts own a triangle at each vertex (exact positions: a mesh's shared vertex is the
    // same value in every triangle that uses it).
    let key = |v: Vec3| v.to_array().map(f32::to_bits);
    let mut parts_at: HashMap<[u32; 3], u8> = HashMap::default();
    for (k, &t) in traceable.iter().enumerate() {
        for v in triangles[t as usize] {
            *parts_at.entry(key(v)).or_default() |= 1 << owner[k];
        }
    }
    for (p, part) in parts.iter_mut().enumerate().skip(1) {
        let frame = part.object_from_part.transpose();
        let own_bounds = part.own.iter().fold(Bounds::EMPTY, |b, &t| {
            b.union(Bounds::of_points(&triangles[t as usize].map(|v| frame * v)))
        });
        let pad = own_bounds.extent().max_element() * SEAM_PAD;
        let mut seam = Vec::new();
        for (k, &t) in traceable.iter().enumerate() {
            if owner[k] as usize == p {
                continue;
            }
            let tri = &triangles[t as usize];
            let shared = tri
                .iter()
                .filter(|&&v| parts_at[&key(v)] & (1 << p) != 0)
                .fold(Bounds::EMPTY, |b, &v| b.with_point(frame * v));
            if shared.min.x > shared.max.x {
                continue;
            }
            let padded = Bounds {
                min: shared.min - pad,
                max: shared.max + pad,
            };
            seam.push((
                t,
                padded.intersection(Bounds::of_points(&tri.map(|v| frame * v))),
            ));
        }
        part.seam = seam;
    }
    Some(parts)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A square in the xy plane cut into `n` diagonal strips of two slivers each.
    fn diagonal_strips(n: u32) -> Vec<[Vec3; 3]> {
        let p = |u: u32, v: u32| Vec3::new(u as f32 / n as f32, v as f32 / n as f32, 0.0);
        let mut tris = Vec::new();
        for i in 0..n {
            tris.push([p(i, 0), p(i + 1, 0), p(0, i + 1)]);
            if i > 0 {
                tris.push([p(i, 0), p(0, i + 1), p(0, i)]);
            }
        }
        tris
    }

    #[test]
    fn parallel_slivers_get_a_frame_along_them() {
        let mut tris = diagonal_strips(2000);
        // An ordinary triangle sharing the longest strip's corner vertex.
        tris.push([Vec3::X, Vec3::new(1.1, 0.0, 0.0), Vec3::new(1.0, -0.1, 0.0)]);
        let traceable: Vec<u32> = (0..tris.len() as u32).collect();
        let parts = partition(&tris, &traceable, 8.0).expect("an oriented part");
        assert_eq!(parts.len(), 2);
        // The strips near the corner are too short to be slivers the frame helps much.
        assert!(parts[1].own.len() > 3900, "{}", parts[1].own.len());
        assert!(parts[0].own.contains(&(tris.len() as u32 - 1)));
        let frame = parts[1].object_from_part.transpose();
        let rotated = tris[1000].map(|v| frame * v);
        assert!(waste(&rotated) < 3.0, "{}", waste(&rotated));
        // Every triangle is owned once.
        let mut owned: Vec<u32> = parts.iter().flat_map(|p| p.own.clone()).collect();
        owned.sort_unstable();
        assert_eq!(owned, traceable);
        // The ordinary triangle touches a sliver's corner: it is a seam copy in their part,
        // its box around the shared vertex only.
        let (_, b) = parts[1]
            .seam
            .iter()
            .find(|(t, _)| *t == tris.len() as u32 - 1)
            .expect("a seam copy");
        assert!(b.extent().max_element() < 0.01, "{b:?}");
    }

    #[test]
    fn ordinary_meshes_stay_one_part() {
        let p = |u: u32, v: u32| Vec3::new(u as f32, v as f32, 0.0);
        let mut tris = Vec::new();
        for i in 0..40 {
            for j in 0..40 {
                tris.push([p(i, j), p(i + 1, j), p(i, j + 1)]);
                tris.push([p(i + 1, j), p(i + 1, j + 1), p(i, j + 1)]);
            }
        }
        let traceable: Vec<u32> = (0..tris.len() as u32).collect();
        assert_eq!(partition(&tris, &traceable, 8.0), None);
    }
}
