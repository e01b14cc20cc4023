//! A mesh's triangle data (positions, normals, texture coordinates, indices) copied out of `Assets<Mesh>` a slice per
//! frame, for its BLAS build on the task pool: a task cannot borrow the asset, and copying a
//! 1M-triangle mesh at once (tens of megabytes) would hold up the frame it happens in.

use bevy::{
    asset::RenderAssetUsages,
    mesh::{Indices, Mesh, PrimitiveTopology, VertexAttributeValues},
};

use super::gather::{GatherError, triangle_list_positions};

/// Bytes copied per frame, over all meshes being copied: about a millisecond of memcpy.
pub(crate) const COPY_BUDGET_BYTES: usize = 4 << 20;

/// A copy in progress.
pub(crate) struct MeshCopy {
    positions: Vec<[f32; 3]>,
    normals: Option<Vec<[f32; 3]>>,
    uvs: Option<Vec<[f32; 2]>>,
    indices: Option<Vec<u32>>,
}

/// How far a [`MeshCopy::step`] got.
pub(crate) enum CopyStep {
    /// More to copy next frame.
    More,
    /// The copy, as a mesh with only those attributes.
    Done(Box<Mesh>),
    /// The asset's arrays changed length since the copy started: start again.
    Changed,
}

impl MeshCopy {
    /// An empty copy of `mesh`, or why gathering would skip it whole.
    pub(crate) fn new(mesh: &Mesh) -> Result<Self, GatherError> {
        let vertices = triangle_list_positions(mesh)?.len();
        let normals = match mesh.try_attribute_option(Mesh::ATTRIBUTE_NORMAL)? {
            Some(VertexAttributeValues::Float32x3(n)) if n.len() == vertices => {
                Some(Vec::with_capacity(vertices))
            }
            _ => None,
        };
        let uvs = match mesh.try_attribute_option(Mesh::ATTRIBUTE_UV_0)? {
            Some(VertexAttributeValues::Float32x2(uv)) if uv.len() == vertices => {
                Some(Vec::with_capacity(vertices))
            }
            _ => None,
        };
        let indices = mesh
            .try_indices_option()?
            .map(|i| Vec::with_capacity(i.len()));
        Ok(Self {
            positions: Vec::with_capacity(vertices),
            normals,
            uvs,
            indices,
        })
    }

    /// Copies up to `budget` bytes more of `mesh` (taking them off `budget`).
    pub(crate) fn step(&mut self, mesh: &Mesh, budget: &mut usize) -> CopyStep {
        let Ok(Some(VertexAttributeValues::Float32x3(positions))) =
            mesh.try_attribute_option(Mesh::ATTRIBUTE_POSITION)
        else {
            return CopyStep::Changed;
        };
        if positions.len() != self.positions.capacity() {
            return CopyStep::Changed;
        }
        copy_part(&mut self.positions, positions, budget);
        if let Some(normals) = self.normals.as_mut() {
            match mesh.try_attribute_option(Mesh::ATTRIBUTE_NORMAL) {
                Ok(Some(VertexAttributeValues::Float32x3(n))) if n.len() == normals.capacity() => {
                    copy_part(normals, n, budget)
                }
                _ => return CopyStep::Changed,
            }
        }
        if let Some(uvs) = self.uvs.as_mut() {
            match mesh.try_attribute_option(Mesh::ATTRIBUTE_UV_0) {
                Ok(Some(VertexAttributeValues::Float32x2(uv))) if uv.len() == uvs.capacity() => {
                    copy_part(uvs, uv, budget)
                }
                _ => return CopyStep::Changed,
            }
        }
        if let Some(indices) = self.indices.as_mut() {
            let done = indices.len();
            let take = (*budget / 4).min(indices.capacity() - done);
            match mesh.try_indices_option() {
                Ok(Some(Indices::U32(i))) if i.len() == indices.capacity() => {
                    indices.extend_from_slice(&i[done..done + take])
                }
                Ok(Some(Indices::U16(i))) if i.len() == indices.capacity() => {
                    indices.extend(i[done..done + take].iter().map(|&i| i as u32))
                }
                _ => return CopyStep::Changed,
            }
            *budget -= take * 4;
        }
        let complete = |v: usize, c: usize| v == c;
        if !complete(self.positions.len(), self.positions.capacity())
            || self
                .normals
                .as_ref()
                .is_some_and(|n| !complete(n.len(), n.capacity()))
            || self
                .uvs
                .as_ref()
                .is_some_and(|n| !complete(n.len(), n.capacity()))
            || self
                .indices
                .as_ref()
                .is_some_and(|i| !complete(i.len(), i.capacity()))
        {
            return CopyStep::More;
        }
        let mut copy = Mesh::new(
            PrimitiveTopology::TriangleList,
            RenderAssetUsages::MAIN_WORLD,
        )
        .with_inserted_attribute(
            Mesh::ATTRIBUTE_POSITION,
            std::mem::take(&mut self.positions),
        );
        if let Some(normals) = self.normals.take() {
            copy.insert_attribute(Mesh::ATTRIBUTE_NORMAL, normals);
        }
        if let Some(uvs) = self.uvs.take() {
            copy.insert_attribute(Mesh::ATTRIBUTE_UV_0, uvs);
        }
        if let Some(indices) = self.indices.take() {
            copy.insert_indices(Indices::U32(indices));
        }
        CopyStep::Done(Box::new(copy))
    }
}

/// Appends the next elements of `from` to `to` within `budget` bytes.
fn copy_part<T: Copy>(to: &mut Vec<T>, from: &[T], budget: &mut usize) {
    let size = size_of::<T>();
    let done = to.len();
    let take = (*budget / size).min(from.len() - done);
    to.extend_from_slice(&from[done..done + take]);
    *budget -= take * size;
}

#[cfg(test)]
mod tests {
    use super::*;
    use bevy::prelude::{Meshable, Sphere};

    #[test]
    fn a_copy_in_slices_is_the_mesh() {
        let mesh: Mesh = Sphere::new(1.0).mesh().uv(64, 32);
        let mut copy = MeshCopy::new(&mesh).unwrap();
        let mut steps = 0;
        let copied = loop {
            steps += 1;
            let mut budget = 1000;
            match copy.step(&mesh, &mut budget) {
                CopyStep::Done(m) => break m,
                CopyStep::More => assert!(budget < 12, "a step uses its budget"),
                CopyStep::Changed => panic!("the mesh did not change"),
            }
        };
        assert!(steps > 10, "{steps} steps");
        for attribute in [
            Mesh::ATTRIBUTE_POSITION,
            Mesh::ATTRIBUTE_NORMAL,
            Mesh::ATTRIBUTE_UV_0,
        ] {
            assert_eq!(
                copied.attribute(attribute).unwrap().get_bytes(),
                mesh.attribute(attribute).unwrap().get_bytes()
            );
        }
        let widen = |m: &Mesh| m.indices().unwrap().iter().collect::<Vec<usize>>();
        assert_eq!(widen(&copied), widen(&mesh));
    }
}
