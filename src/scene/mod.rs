//! What the scene becomes on the GPU: gathering Bevy meshes into world-space triangles
//! ([`gather`]), the BVH over them ([`bvh`]), its storage buffers ([`gpu`]), and the systems that
//! keep it current as the app changes ([`extract`]).

pub mod bvh;
pub mod extract;
pub mod gather;
pub mod geometry;
pub mod gpu;
pub mod lights;
pub mod materials;

pub use bvh::SceneBvh;
pub use extract::{SceneBvhPlugin, TracedGiScene, TracedGiSceneStats};
pub use geometry::SceneGeometry;
