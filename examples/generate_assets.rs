//! Writes the glTF scenes in `assets/`: `cargo run --example generate_assets`.
//!
//! - `cornell_box.glb`: the Cornell box (original dimensions and colours, metres), an emissive
//!   ceiling panel and a point light just under it;
//! - `atrium.glb`: a courtyard with two arcades of columns and arches under an open sky lit by
//!   the sun, more than 100,000 triangles;
//! - `slats.glb`: a room lit through a blind of thin slats with small gaps, and a shelf of small
//!   objects: detail where AO matters;
//! - `emissive_room.glb`: a closed room lit only by an emissive ceiling panel (no punctual
//!   lights, no sky), with a few objects: all its light is indirect, and it comes from a small
//!   emitter that cosine rays rarely find;
//! - `textured_yard.glb`: textures as third-party exporters write them: a floor tiled by a
//!   repeating checker through `KHR_texture_transform`, a wall with an emissive sign, and a fence
//!   cut out of quads by an alpha mask (`MASK`) between the sun and a wall;
//! - `skinned_arm.glb`: the tests' arm (`harness::skinned::arm_mesh`) as a glTF character part:
//!   skinned to two joints ("Upper", "Fore"), one morph target thickening the forearm, and a
//!   looping two-second animation ("Wave") of both joints' rotations and the morph weight.
//!
//! Geometry is written in world space with normals, one mesh per material.

use std::{borrow::Cow, collections::BTreeMap, f32::consts::PI, path::Path};

use bevy::math::{Quat, Vec3};
use gltf::json::{
    self as json, Index,
    extensions::scene::khr_lights_punctual as lights,
    validation::{Checked::Valid, USize64},
};

/// Triangles with per-vertex normals (and texture coordinates where a quad gives them) for one
/// material.
#[derive(Default)]
struct MeshBuilder {
    positions: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
    uvs: Vec<[f32; 2]>,
    indices: Vec<u32>,
}

impl MeshBuilder {
    /// A quad; its texture coordinates run 0 → 1 from the first corner to the second (u) and
    /// to the fourth (v).
    fn quad(&mut self, corners: [Vec3; 4], normal: Vec3) {
        let base = self.positions.len() as u32;
        // Shapes written without texture coordinates before this quad get zeros.
        self.uvs.resize(self.positions.len(), [0.0; 2]);
        for (c, uv) in corners
            .into_iter()
            .zip([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
        {
            self.positions.push(c.to_array());
            self.normals.push(normal.to_array());
            self.uvs.push(uv);
        }
        self.indices
            .extend([base, base + 1, base + 2, base, base + 2, base + 3]);
    }

    /// A box of `size` centred at `center`, turned by `angle` about +y.
    fn cuboid(&mut self, center: Vec3, size: Vec3, angle: f32) {
        let r = Quat::from_rotation_y(angle);
        let h = size / 2.0;
        for axis in 0..3 {
            for sign in [-1.0f32, 1.0] {
                let mut n = Vec3::ZERO;
                n[axis] = sign;
                let (u, v) = (
                    Vec3::from_array(std::array::from_fn(|i| {
                        if i == (axis + 1) % 3 { 1.0 } else { 0.0 }
                    })),
                    Vec3::from_array(std::array::from_fn(|i| {
                        if i == (axis + 2) % 3 { 1.0 } else { 0.0 }
                    })),
                );
                let (u, v) = if sign > 0.0 { (u, v) } else { (v, u) };
                let c = n * h;
                let (du, dv) = (u * h, v * h);
                let corners =
                    [c - du - dv, c + du - dv, c + du + dv, c - du + dv].map(|p| center + r * p);
                self.quad(corners, r * n);
            }
        }
    }

    /// An upright cylinder (closed at the top) from `base` up `height`, `segments` around and
    /// `rings` high.
    fn column(&mut self, base: Vec3, radius: f32, height: f32, segments: u32, rings: u32) {
        for s in 0..segments {
            let a0 = 2.0 * PI * s as f32 / segments as f32;
            let a1 = 2.0 * PI * (s + 1) as f32 / segments as f32;
            let (n0, n1) = (
                Vec3::new(a0.cos(), 0.0, a0.sin()),
                Vec3::new(a1.cos(), 0.0, a1.sin()),
            );
            for r in 0..rings {
                let (y0, y1) = (
                    height * r as f32 / rings as f32,
                    height * (r + 1) as f32 / rings as f32,
                );
                let b = self.positions.len() as u32;
                for (n, y) in [(n0, y0), (n1, y0), (n1, y1), (n0, y1)] {
                    self.positions
                        .push((base + n * radius + Vec3::Y * y).to_array());
                    self.normals.push(n.to_array());
                }
                self.indices.extend([b, b + 2, b + 1, b, b + 3, b + 2]);
            }
        }
    }

    /// A semicircular arch in the x-y plane at depth `z`, spanning `x0..x1` on top of height
    /// `spring`, `thickness` deep, as solid masonry: its curved underside, the spandrels between
    /// it and the crown's height (front and back faces), and a slab over it.
    fn arch(&mut self, x0: f32, x1: f32, spring: f32, z: f32, thickness: f32, segments: u32) {
        let center = Vec3::new((x0 + x1) / 2.0, spring, z);
        let radius = (x1 - x0) / 2.0;
        let crown = spring + radius;
        let p = |a: f32, dz: f32| center + Vec3::new(a.cos() * radius, a.sin() * radius, dz);
        for s in 0..segments {
            let a0 = PI * s as f32 / segments as f32;
            let a1 = PI * (s + 1) as f32 / segments as f32;
            // The underside faces the arch's centre, and is wound so (counter-clockwise seen
            // from there): wound the other way, Bevy culls what the tracer hits, and the
            // rasterised image shows the slab 2 cm above an arch it does not draw.
            let n = |a: f32| -Vec3::new(a.cos(), a.sin(), 0.0);
            let b = self.positions.len() as u32;
            for (a, dz) in [
                (a0, -thickness / 2.0),
                (a1, -thickness / 2.0),
                (a1, thickness / 2.0),
                (a0, thickness / 2.0),
            ] {
                self.positions.push(p(a, dz).to_array());
                self.normals.push(n(a).to_array());
            }
            self.indices.extend([b, b + 2, b + 1, b, b + 3, b + 2]);
            // The spandrels up to the crown's height, so that no gap opens between the arch
            // and the slab.
            for (dz, normal) in [(-thickness / 2.0, Vec3::NEG_Z), (thickness / 2.0, Vec3::Z)] {
                let above = |a: f32| Vec3::new(p(a, dz).x, crown, p(a, dz).z);
                self.facing_triangles([p(a0, dz), p(a1, dz), above(a1), above(a0)], normal);
            }
        }
        // The wall above the arch, front and back faces, as a slab.
        self.cuboid(
            center + Vec3::Y * (radius + 0.25),
            Vec3::new(x1 - x0, 0.5, thickness),
            0.0,
        );
    }

    /// The two triangles of the quad `corners` (in order round it), each wound to face
    /// `normal`, leaving out those of no area (where two corners meet).
    fn facing_triangles(&mut self, corners: [Vec3; 4], normal: Vec3) {
        for [a, b, c] in [[0, 1, 2], [0, 2, 3]].map(|t| t.map(|i| corners[i])) {
            // Along the winding's face normal, twice the triangle's area long.
            let face = (b - a).cross(c - a);
            if face.length() < 1e-6 {
                continue;
            }
            let base = self.positions.len() as u32;
            let ordered = if face.dot(normal) >= 0.0 {
                [a, b, c]
            } else {
                [a, c, b]
            };
            for v in ordered {
                self.positions.push(v.to_array());
                self.normals.push(normal.to_array());
            }
            self.indices.extend([base, base + 1, base + 2]);
        }
    }

    /// A horizontal grid of `n` × `n` quads (a finely tessellated floor).
    fn floor(&mut self, center: Vec3, size: f32, n: u32) {
        let step = size / n as f32;
        let origin = center - Vec3::new(size / 2.0, 0.0, size / 2.0);
        for i in 0..n {
            for j in 0..n {
                let p = |di: u32, dj: u32| {
                    origin + Vec3::new((i + di) as f32 * step, 0.0, (j + dj) as f32 * step)
                };
                self.quad([p(0, 0), p(0, 1), p(1, 1), p(1, 0)], Vec3::Y);
            }
        }
    }
}

/// A material and the triangles that use it.
struct Part {
    name: &'static str,
    color: [f32; 3],
    emissive: Option<([f32; 3], f32)>,
    texture: Option<Texture>,
    mesh: MeshBuilder,
}

fn part(name: &'static str, color: [f32; 3]) -> Part {
    Part {
        name,
        color,
        emissive: None,
        texture: None,
        mesh: MeshBuilder::default(),
    }
}

/// A part's texture: sRGB RGBA8 texels written as an embedded PNG.
struct Texture {
    width: u32,
    height: u32,
    texels: Vec<[u8; 4]>,
    /// The sampler repeats (else it clamps).
    repeat: bool,
    /// `KHR_texture_transform` scale of the texture coordinates.
    scale: [f32; 2],
    /// The emissive texture (else the base colour's).
    emissive: bool,
    /// `alphaMode: MASK` with this cutoff.
    alpha_cutoff: Option<f32>,
}

impl Texture {
    fn png(&self) -> Vec<u8> {
        let mut png = Vec::new();
        image::RgbaImage::from_raw(self.width, self.height, self.texels.concat())
            .expect("texels fill the image")
            .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .expect("PNG encoded");
        png
    }
}

/// A light node: glTF units (candela for point lights, lux for the sun).
struct Light {
    kind: lights::Type,
    color: [f32; 3],
    intensity: f32,
    translation: Vec3,
    rotation: Quat,
}

fn write_glb(path: &Path, parts: &[Part], scene_lights: &[Light]) -> usize {
    let mut root = json::Root::default();
    let mut bin: Vec<u8> = Vec::new();
    let mut nodes = Vec::new();
    let mut triangles = 0;
    let view = |root: &mut json::Root, bin: &mut Vec<u8>, bytes: &[u8], target| {
        let offset = bin.len();
        bin.extend_from_slice(bytes);
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        root.push(json::buffer::View {
            buffer: Index::new(0),
            byte_length: USize64::from(bytes.len()),
            byte_offset: Some(USize64::from(offset)),
            byte_stride: None,
            extensions: None,
            extras: Default::default(),
            name: None,
            target: Some(Valid(target)),
        })
    };
    let accessor = |root: &mut json::Root,
                    view,
                    count: usize,
                    ty,
                    component,
                    min: Option<json::Value>,
                    max: Option<json::Value>| {
        root.push(json::Accessor {
            buffer_view: Some(view),
            byte_offset: None,
            count: USize64::from(count),
            component_type: Valid(json::accessor::GenericComponentType(component)),
            extensions: None,
            extras: Default::default(),
            type_: Valid(ty),
            min,
            max,
            name: None,
            normalized: false,
            sparse: None,
        })
    };
    for p in parts {
        let m = &p.mesh;
        triangles += m.indices.len() / 3;
        let (lo, hi) = m
            .positions
            .iter()
            .fold(([f32::MAX; 3], [f32::MIN; 3]), |(lo, hi), v| {
                (
                    std::array::from_fn(|i| lo[i].min(v[i])),
                    std::array::from_fn(|i| hi[i].max(v[i])),
                )
            });
        let pv = view(
            &mut root,
            &mut bin,
            bytemuck::cast_slice(&m.positions),
            json::buffer::Target::ArrayBuffer,
        );
        let nv = view(
            &mut root,
            &mut bin,
            bytemuck::cast_slice(&m.normals),
            json::buffer::Target::ArrayBuffer,
        );
        let iv = view(
            &mut root,
            &mut bin,
            bytemuck::cast_slice(&m.indices),
            json::buffer::Target::ElementArrayBuffer,
        );
        use json::accessor::{ComponentType, Type};
        let pa = accessor(
            &mut root,
            pv,
            m.positions.len(),
            Type::Vec3,
            ComponentType::F32,
            Some(json::Value::from(lo.to_vec())),
            Some(json::Value::from(hi.to_vec())),
        );
        let na = accessor(
            &mut root,
            nv,
            m.normals.len(),
            Type::Vec3,
            ComponentType::F32,
            None,
            None,
        );
        let ia = accessor(
            &mut root,
            iv,
            m.indices.len(),
            Type::Scalar,
            ComponentType::U32,
            None,
            None,
        );
        let mut attributes = BTreeMap::from([
            (Valid(json::mesh::Semantic::Positions), pa),
            (Valid(json::mesh::Semantic::Normals), na),
        ]);
        // Texture coordinates only where a texture reads them (the other scenes stay as they
        // were written before textures).
        let mut texture_info = None;
        if let Some(t) = &p.texture {
            let mut uvs = m.uvs.clone();
            uvs.resize(m.positions.len(), [0.0; 2]);
            let uv_view = view(
                &mut root,
                &mut bin,
                bytemuck::cast_slice(&uvs),
                json::buffer::Target::ArrayBuffer,
            );
            let ua = accessor(
                &mut root,
                uv_view,
                uvs.len(),
                Type::Vec2,
                ComponentType::F32,
                None,
                None,
            );
            attributes.insert(Valid(json::mesh::Semantic::TexCoords(0)), ua);
            let png = t.png();
            let offset = bin.len();
            bin.extend_from_slice(&png);
            while !bin.len().is_multiple_of(4) {
                bin.push(0);
            }
            let png_view = root.push(json::buffer::View {
                buffer: Index::new(0),
                byte_length: USize64::from(png.len()),
                byte_offset: Some(USize64::from(offset)),
                byte_stride: None,
                extensions: None,
                extras: Default::default(),
                name: None,
                target: None,
            });
            let image = root.push(json::Image {
                buffer_view: Some(png_view),
                mime_type: Some(json::image::MimeType("image/png".into())),
                name: Some(p.name.into()),
                uri: None,
                extensions: None,
                extras: Default::default(),
            });
            let wrap = if t.repeat {
                json::texture::WrappingMode::Repeat
            } else {
                json::texture::WrappingMode::ClampToEdge
            };
            let sampler = root.push(json::texture::Sampler {
                mag_filter: Some(Valid(json::texture::MagFilter::Nearest)),
                min_filter: Some(Valid(json::texture::MinFilter::Linear)),
                wrap_s: Valid(wrap),
                wrap_t: Valid(wrap),
                ..Default::default()
            });
            let texture = root.push(json::Texture {
                name: Some(p.name.into()),
                sampler: Some(sampler),
                source: image,
                extensions: None,
                extras: Default::default(),
            });
            texture_info = Some(json::texture::Info {
                index: texture,
                tex_coord: 0,
                extensions: (t.scale != [1.0; 2]).then(|| json::extensions::texture::Info {
                    texture_transform: Some(json::extensions::texture::TextureTransform {
                        scale: json::extensions::texture::TextureTransformScale(t.scale),
                        ..Default::default()
                    }),
                    ..Default::default()
                }),
                extras: Default::default(),
            });
        }
        let emissive_texture = texture_info
            .clone()
            .filter(|_| p.texture.as_ref().is_some_and(|t| t.emissive));
        let base_color_texture =
            texture_info.filter(|_| p.texture.as_ref().is_some_and(|t| !t.emissive));
        let alpha_cutoff = p.texture.as_ref().and_then(|t| t.alpha_cutoff);
        let material = root.push(json::Material {
            name: Some(p.name.into()),
            pbr_metallic_roughness: json::material::PbrMetallicRoughness {
                base_color_factor: json::material::PbrBaseColorFactor([
                    p.color[0], p.color[1], p.color[2], 1.0,
                ]),
                metallic_factor: json::material::StrengthFactor(0.0),
                roughness_factor: json::material::StrengthFactor(1.0),
                base_color_texture,
                ..Default::default()
            },
            emissive_texture,
            alpha_mode: Valid(if alpha_cutoff.is_some() {
                json::material::AlphaMode::Mask
            } else {
                json::material::AlphaMode::Opaque
            }),
            alpha_cutoff: alpha_cutoff.map(json::material::AlphaCutoff),
            emissive_factor: json::material::EmissiveFactor(p.emissive.map_or([0.0; 3], |e| e.0)),
            extensions: p
                .emissive
                .map(|(_, strength)| json::extensions::material::Material {
                    emissive_strength: Some(json::extensions::material::EmissiveStrength {
                        emissive_strength: json::extensions::material::EmissiveStrengthFactor(
                            strength,
                        ),
                    }),
                    ..Default::default()
                }),
            ..Default::default()
        });
        let mesh = root.push(json::Mesh {
            extensions: None,
            extras: Default::default(),
            name: Some(p.name.into()),
            primitives: vec![json::mesh::Primitive {
                attributes,
                extensions: None,
                extras: Default::default(),
                indices: Some(ia),
                material: Some(material),
                mode: Valid(json::mesh::Mode::Triangles),
                targets: None,
            }],
            weights: None,
        });
        nodes.push(root.push(json::Node {
            mesh: Some(mesh),
            name: Some(p.name.into()),
            ..Default::default()
        }));
    }
    let mut light_defs = Vec::new();
    for (i, l) in scene_lights.iter().enumerate() {
        light_defs.push(lights::Light {
            color: l.color,
            extensions: None,
            extras: Default::default(),
            intensity: l.intensity,
            name: None,
            range: None,
            spot: None,
            type_: Valid(l.kind),
        });
        nodes.push(root.push(json::Node {
            translation: Some(l.translation.to_array()),
            rotation: Some(json::scene::UnitQuaternion(l.rotation.to_array())),
            extensions: Some(json::extensions::scene::Node {
                khr_lights_punctual: Some(lights::KhrLightsPunctual {
                    light: Index::new(i as u32),
                }),
                ..Default::default()
            }),
            ..Default::default()
        }));
    }
    if !light_defs.is_empty() {
        root.extensions = Some(json::extensions::root::Root {
            khr_lights_punctual: Some(json::extensions::root::KhrLightsPunctual {
                lights: light_defs,
            }),
            ..Default::default()
        });
        root.extensions_used.push("KHR_lights_punctual".into());
    }
    if parts.iter().any(|p| p.emissive.is_some()) {
        root.extensions_used
            .push("KHR_materials_emissive_strength".into());
    }
    if parts
        .iter()
        .any(|p| p.texture.as_ref().is_some_and(|t| t.scale != [1.0; 2]))
    {
        root.extensions_used.push("KHR_texture_transform".into());
    }
    root.push(json::Buffer {
        byte_length: USize64::from(bin.len()),
        extensions: None,
        extras: Default::default(),
        name: None,
        uri: None,
    });
    let scene = root.push(json::Scene {
        extensions: None,
        extras: Default::default(),
        name: None,
        nodes,
    });
    root.scene = Some(scene);
    let mut json_bytes = json::serialize::to_vec(&root).expect("glTF JSON");
    while !json_bytes.len().is_multiple_of(4) {
        json_bytes.push(b' ');
    }
    let glb = gltf::binary::Glb {
        header: gltf::binary::Header {
            magic: *b"glTF",
            version: 2,
            length: (12 + 8 + json_bytes.len() + 8 + bin.len()) as u32,
        },
        json: Cow::Owned(json_bytes),
        bin: Some(Cow::Owned(bin)),
    };
    glb.to_writer(std::fs::File::create(path).expect("writable assets/"))
        .expect("GLB written");
    triangles
}

fn cornell_box() -> (Vec<Part>, Vec<Light>) {
    let (w, h, d, wall) = (5.56, 5.49, 5.59, 0.02);
    let mut white = part("white", [0.725, 0.71, 0.68]);
    let mut red = part("red", [0.63, 0.065, 0.05]);
    let mut green = part("green", [0.14, 0.45, 0.091]);
    white.mesh.cuboid(
        Vec3::new(0.0, -wall / 2.0, -d / 2.0),
        Vec3::new(w, wall, d),
        0.0,
    );
    white.mesh.cuboid(
        Vec3::new(0.0, h + wall / 2.0, -d / 2.0),
        Vec3::new(w, wall, d),
        0.0,
    );
    white.mesh.cuboid(
        Vec3::new(0.0, h / 2.0, -d - wall / 2.0),
        Vec3::new(w, h, wall),
        0.0,
    );
    red.mesh.cuboid(
        Vec3::new(-w / 2.0 - wall / 2.0, h / 2.0, -d / 2.0),
        Vec3::new(wall, h, d),
        0.0,
    );
    green.mesh.cuboid(
        Vec3::new(w / 2.0 + wall / 2.0, h / 2.0, -d / 2.0),
        Vec3::new(wall, h, d),
        0.0,
    );
    white
        .mesh
        .cuboid(Vec3::new(0.95, 0.825, -1.7), Vec3::splat(1.65), -0.29);
    white.mesh.cuboid(
        Vec3::new(-0.9, 1.65, -3.7),
        Vec3::new(1.65, 3.30, 1.65),
        0.29,
    );
    let mut lamp = part("light", [0.0; 3]);
    // The original's radiance (17, 12, 4) as emissive colour × strength.
    lamp.emissive = Some(([1.0, 12.0 / 17.0, 4.0 / 17.0], 17.0));
    lamp.mesh.cuboid(
        Vec3::new(0.0, h - 0.006, -d / 2.0),
        Vec3::new(1.30, 0.01, 1.05),
        0.0,
    );
    let light = Light {
        kind: lights::Type::Point,
        color: [1.0, 0.85, 0.6],
        // Candela: Bevy reads 4π × this in lumens (about 400,000 lm).
        intensity: 32_000.0,
        translation: Vec3::new(0.0, h - 0.3, -d / 2.0),
        rotation: Quat::IDENTITY,
    };
    (vec![white, red, green, lamp], vec![light])
}

fn atrium() -> (Vec<Part>, Vec<Light>) {
    let mut stone = part("stone", [0.75, 0.7, 0.62]);
    let mut floor = part("floor", [0.55, 0.5, 0.45]);
    let mut red = part("red_cloth", [0.7, 0.08, 0.06]);
    let (length, width, height): (f32, f32, f32) = (24.0, 12.0, 8.0);
    floor.mesh.floor(Vec3::ZERO, length.max(width) + 4.0, 180);
    // Side walls and end walls; the roof is open.
    stone.mesh.cuboid(
        Vec3::new(0.0, height / 2.0, -width / 2.0 - 0.2),
        Vec3::new(length, height, 0.4),
        0.0,
    );
    stone.mesh.cuboid(
        Vec3::new(0.0, height / 2.0, width / 2.0 + 0.2),
        Vec3::new(length, height, 0.4),
        0.0,
    );
    stone.mesh.cuboid(
        Vec3::new(-length / 2.0 - 0.2, height / 2.0, 0.0),
        Vec3::new(0.4, height, width),
        0.0,
    );
    // Two arcades: columns 3 m apart, arches springing from them.
    let columns = 8;
    let spacing = length / columns as f32;
    for side in [-1.0f32, 1.0] {
        let z = side * (width / 2.0 - 2.5);
        for i in 0..=columns {
            let x = -length / 2.0 + i as f32 * spacing;
            stone.mesh.column(Vec3::new(x, 0.0, z), 0.3, 4.0, 48, 24);
        }
        for i in 0..columns {
            let x = -length / 2.0 + i as f32 * spacing;
            stone.mesh.arch(x + 0.3, x + spacing - 0.3, 4.0, z, 0.6, 48);
        }
        // Above each column, the pier between two arches, up to their slabs' tops.
        for i in 0..=columns {
            let x = -length / 2.0 + i as f32 * spacing;
            stone
                .mesh
                .cuboid(Vec3::new(x, 4.85, z), Vec3::new(0.6, 1.7, 0.6), 0.0);
        }
        // A walkway roof behind each arcade.
        stone.mesh.cuboid(
            Vec3::new(0.0, 5.8, side * (width / 2.0 - 1.2)),
            Vec3::new(length, 0.2, 2.6),
            0.0,
        );
    }
    // A red banner on the end wall: colour to bleed.
    red.mesh.cuboid(
        Vec3::new(-length / 2.0 + 0.05, 4.0, 0.0),
        Vec3::new(0.05, 5.0, 3.0),
        0.0,
    );
    let sun = Light {
        kind: lights::Type::Directional,
        color: [1.0, 0.95, 0.85],
        // Lux, for Bevy's default exposure (EV100 9.7): a bright overcast day rather than noon.
        intensity: 3_000.0,
        translation: Vec3::new(0.0, 20.0, 0.0),
        rotation: Quat::from_rotation_x(-1.0) * Quat::from_rotation_y(0.4),
    };
    (vec![stone, floor, red], vec![sun])
}

fn slats() -> (Vec<Part>, Vec<Light>) {
    let mut white = part("plaster", [0.8, 0.78, 0.75]);
    let mut wood = part("wood", [0.45, 0.3, 0.18]);
    let mut blue = part("blue", [0.1, 0.2, 0.6]);
    let (w, h, d) = (6.0, 3.0, 6.0);
    white
        .mesh
        .cuboid(Vec3::new(0.0, -0.05, 0.0), Vec3::new(w, 0.1, d), 0.0);
    white
        .mesh
        .cuboid(Vec3::new(0.0, h + 0.05, 0.0), Vec3::new(w, 0.1, d), 0.0);
    white.mesh.cuboid(
        Vec3::new(0.0, h / 2.0, -d / 2.0 - 0.05),
        Vec3::new(w, h, 0.1),
        0.0,
    );
    white.mesh.cuboid(
        Vec3::new(-w / 2.0 - 0.05, h / 2.0, 0.0),
        Vec3::new(0.1, h, d),
        0.0,
    );
    // The window wall (+x) has an opening from z = -2 to 2, y = 0.5 to 2.5 covered by slats.
    white.mesh.cuboid(
        Vec3::new(w / 2.0 + 0.05, 0.25, 0.0),
        Vec3::new(0.1, 0.5, d),
        0.0,
    );
    white.mesh.cuboid(
        Vec3::new(w / 2.0 + 0.05, 2.75, 0.0),
        Vec3::new(0.1, 0.5, d),
        0.0,
    );
    white.mesh.cuboid(
        Vec3::new(w / 2.0 + 0.05, 1.5, -2.5),
        Vec3::new(0.1, 2.0, 1.0),
        0.0,
    );
    white.mesh.cuboid(
        Vec3::new(w / 2.0 + 0.05, 1.5, 2.5),
        Vec3::new(0.1, 2.0, 1.0),
        0.0,
    );
    // 1 cm slats every 3 cm: 2 cm gaps.
    let mut y = 0.515;
    while y < 2.5 {
        wood.mesh.cuboid(
            Vec3::new(w / 2.0 - 0.05, y, 0.0),
            Vec3::new(0.08, 0.01, 4.0),
            0.0,
        );
        y += 0.03;
    }
    // A shelf with rows of small boxes 1 cm apart: creases for AO.
    wood.mesh
        .cuboid(Vec3::new(-1.0, 0.8, -2.6), Vec3::new(3.0, 0.04, 0.5), 0.0);
    for i in 0..40 {
        let x = -2.4 + i as f32 * 0.07;
        blue.mesh.cuboid(
            Vec3::new(x, 0.82 + 0.1, -2.6),
            Vec3::new(0.06, 0.2, 0.3),
            0.0,
        );
    }
    let sun = Light {
        kind: lights::Type::Directional,
        color: [1.0, 0.95, 0.85],
        intensity: 8_000.0,
        translation: Vec3::new(10.0, 10.0, 0.0),
        // Light travels along the node's -z: from +x, downwards into the room.
        rotation: Quat::from_rotation_arc(Vec3::NEG_Z, Vec3::new(-1.0, -0.6, 0.2).normalize()),
    };
    (vec![white, wood, blue], vec![sun])
}

fn emissive_room() -> (Vec<Part>, Vec<Light>) {
    let mut white = part("plaster", [0.75, 0.74, 0.72]);
    let mut red = part("red", [0.65, 0.08, 0.06]);
    let mut blue = part("blue", [0.08, 0.16, 0.55]);
    let (w, h, d, wall) = (7.0, 3.0, 4.5, 0.1);
    // Floor, ceiling and four walls: closed, so no light comes from outside.
    for (center, size) in [
        (Vec3::new(0.0, -wall / 2.0, 0.0), Vec3::new(w, wall, d)),
        (Vec3::new(0.0, h + wall / 2.0, 0.0), Vec3::new(w, wall, d)),
        (
            Vec3::new(0.0, h / 2.0, -d / 2.0 - wall / 2.0),
            Vec3::new(w + 2.0 * wall, h, wall),
        ),
        (
            Vec3::new(0.0, h / 2.0, d / 2.0 + wall / 2.0),
            Vec3::new(w + 2.0 * wall, h, wall),
        ),
        (
            Vec3::new(w / 2.0 + wall / 2.0, h / 2.0, 0.0),
            Vec3::new(wall, h, d),
        ),
    ] {
        white.mesh.cuboid(center, size, 0.0);
    }
    // The far end wall is red: colour for the room to bleed.
    red.mesh.cuboid(
        Vec3::new(-w / 2.0 - wall / 2.0, h / 2.0, 0.0),
        Vec3::new(wall, h, d),
        0.0,
    );
    // A low block, a tall block and a column: shadows and contact for the panel's light.
    white
        .mesh
        .cuboid(Vec3::new(-1.2, 0.4, -0.9), Vec3::new(0.8, 0.8, 0.8), 0.4);
    blue.mesh
        .cuboid(Vec3::new(-0.6, 0.9, 1.3), Vec3::new(0.6, 1.8, 0.6), -0.3);
    white
        .mesh
        .column(Vec3::new(-2.4, 0.0, -1.4), 0.25, h, 32, 8);
    // The only light: a 1.0 × 0.6 m panel just under the ceiling, 1/50 of its area.
    let mut panel = part("panel", [0.0; 3]);
    // Exposed radiance, as the Cornell box's panel (glTF emissive is not scaled by exposure).
    panel.emissive = Some(([1.0, 0.9, 0.75], 24.0));
    panel.mesh.cuboid(
        Vec3::new(-0.5, h - 0.006, 0.0),
        Vec3::new(1.0, 0.01, 0.6),
        0.0,
    );
    (vec![white, red, blue, panel], Vec::new())
}

fn textured_yard() -> (Vec<Part>, Vec<Light>) {
    let mut white = part("plaster", [0.8, 0.78, 0.75]);
    // An 8 × 8 m floor tiled 4 × 4 times by an 8 × 8 checker: squares of 0.25 m.
    let mut floor = part("checker floor", [1.0; 3]);
    floor.texture = Some(Texture {
        width: 8,
        height: 8,
        texels: (0..64u32)
            .map(|i| {
                if (i % 8 + i / 8).is_multiple_of(2) {
                    [230, 230, 230, 255]
                } else {
                    [180, 30, 20, 255]
                }
            })
            .collect(),
        repeat: true,
        scale: [4.0, 4.0],
        emissive: false,
        alpha_cutoff: None,
    });
    floor.mesh.quad(
        [
            Vec3::new(-4.0, 0.0, -4.0),
            Vec3::new(-4.0, 0.0, 4.0),
            Vec3::new(4.0, 0.0, 4.0),
            Vec3::new(4.0, 0.0, -4.0),
        ],
        Vec3::Y,
    );
    // A back wall, and a sign on it: a bright bar on black, emissive.
    white
        .mesh
        .cuboid(Vec3::new(0.0, 1.5, -4.05), Vec3::new(8.0, 3.0, 0.1), 0.0);
    let mut sign = part("sign", [0.0; 3]);
    sign.emissive = Some(([1.0, 0.8, 0.5], 20.0));
    sign.texture = Some(Texture {
        width: 16,
        height: 8,
        texels: (0..128)
            .map(|i| {
                let (x, y) = (i % 16, i / 16);
                if (2..14).contains(&x) && (3..5).contains(&y) {
                    [255; 4]
                } else {
                    [0, 0, 0, 255]
                }
            })
            .collect(),
        repeat: false,
        scale: [1.0; 2],
        emissive: true,
        alpha_cutoff: None,
    });
    // Counter-clockwise seen from the front (+z), as glTF's front faces are.
    sign.mesh.quad(
        [
            Vec3::new(-1.0, 1.5, -3.99),
            Vec3::new(1.0, 1.5, -3.99),
            Vec3::new(1.0, 2.5, -3.99),
            Vec3::new(-1.0, 2.5, -3.99),
        ],
        Vec3::Z,
    );
    // A fence of 8 upright boards cut out of one 4 × 2 m quad, between the sun and a wall.
    let mut fence = part("fence", [0.45, 0.3, 0.18]);
    fence.texture = Some(Texture {
        width: 16,
        height: 1,
        texels: (0..16u32)
            .map(|x| {
                if x.is_multiple_of(2) {
                    [115, 77, 46, 255]
                } else {
                    [0, 0, 0, 0]
                }
            })
            .collect(),
        repeat: false,
        scale: [1.0; 2],
        emissive: false,
        alpha_cutoff: Some(0.5),
    });
    fence.mesh.quad(
        [
            Vec3::new(-2.0, 0.0, 1.5),
            Vec3::new(2.0, 0.0, 1.5),
            Vec3::new(2.0, 2.0, 1.5),
            Vec3::new(-2.0, 2.0, 1.5),
        ],
        Vec3::Z,
    );
    white
        .mesh
        .cuboid(Vec3::new(0.0, 1.0, -0.5), Vec3::new(4.0, 2.0, 0.1), 0.0);
    let sun = Light {
        kind: lights::Type::Directional,
        color: [1.0, 0.96, 0.9],
        intensity: 20_000.0,
        translation: Vec3::new(0.0, 10.0, 10.0),
        // Towards -z and down: through the fence onto the wall behind it.
        rotation: Quat::from_rotation_x(-0.6),
    };
    (vec![white, floor, sign, fence], vec![sun])
}

fn main() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets");
    std::fs::create_dir_all(&dir).expect("assets/ can be created");
    for (name, (parts, lights)) in [
        ("cornell_box", cornell_box()),
        ("atrium", atrium()),
        ("slats", slats()),
        ("emissive_room", emissive_room()),
        ("textured_yard", textured_yard()),
    ] {
        let path = dir.join(format!("{name}.glb"));
        let triangles = write_glb(&path, &parts, &lights);
        println!("{}: {triangles} triangles", path.display());
    }
    let path = dir.join("skinned_arm.glb");
    let triangles = write_skinned_arm(&path);
    println!("{}: {triangles} triangles", path.display());
}

/// Writes the tests' skinned, morphed arm with its animation; returns its triangle count.
fn write_skinned_arm(path: &Path) -> usize {
    use bevy::mesh::{Mesh, VertexAttributeValues as Values};
    use harness::skinned::{ELBOW, arm_mesh};
    use json::accessor::{ComponentType, Type};
    let mesh = arm_mesh(12, 33);
    let attribute = |id| mesh.attribute(id).expect("the arm's attribute");
    let (
        Values::Float32x3(positions),
        Values::Float32x3(normals),
        Values::Uint16x4(joints),
        Values::Float32x4(weights),
    ) = (
        attribute(Mesh::ATTRIBUTE_POSITION),
        attribute(Mesh::ATTRIBUTE_NORMAL),
        attribute(Mesh::ATTRIBUTE_JOINT_INDEX),
        attribute(Mesh::ATTRIBUTE_JOINT_WEIGHT),
    )
    else {
        panic!("the arm's attribute formats");
    };
    let Some(bevy::mesh::Indices::U32(indices)) = mesh.indices() else {
        panic!("the arm's indices");
    };
    let deltas: Vec<[f32; 3]> = mesh
        .morph_targets()
        .expect("the arm's morph target")
        .iter()
        .map(|d| d.position.to_array())
        .collect();

    let mut root = json::Root::default();
    let mut bin: Vec<u8> = Vec::new();
    // A buffer view of `bytes` and an accessor of `count` elements over it.
    let mut data = |root: &mut json::Root,
                    bytes: &[u8],
                    target: Option<json::buffer::Target>,
                    count: usize,
                    ty: Type,
                    component: ComponentType,
                    bounds: Option<(Vec<f32>, Vec<f32>)>| {
        let offset = bin.len();
        bin.extend_from_slice(bytes);
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        let view = root.push(json::buffer::View {
            buffer: Index::new(0),
            byte_length: USize64::from(bytes.len()),
            byte_offset: Some(USize64::from(offset)),
            byte_stride: None,
            extensions: None,
            extras: Default::default(),
            name: None,
            target: target.map(Valid),
        });
        let (min, max) = bounds.map_or((None, None), |(lo, hi)| {
            (Some(json::Value::from(lo)), Some(json::Value::from(hi)))
        });
        root.push(json::Accessor {
            buffer_view: Some(view),
            byte_offset: None,
            count: USize64::from(count),
            component_type: Valid(json::accessor::GenericComponentType(component)),
            extensions: None,
            extras: Default::default(),
            type_: Valid(ty),
            min,
            max,
            name: None,
            normalized: false,
            sparse: None,
        })
    };
    let bounds = |v: &[[f32; 3]]| {
        let lo = (0..3).map(|i| v.iter().map(|p| p[i]).fold(f32::MAX, f32::min));
        let hi = (0..3).map(|i| v.iter().map(|p| p[i]).fold(f32::MIN, f32::max));
        Some((lo.collect(), hi.collect()))
    };
    let vertex = Some(json::buffer::Target::ArrayBuffer);
    let n = positions.len();
    let position = data(
        &mut root,
        bytemuck::cast_slice(positions),
        vertex,
        n,
        Type::Vec3,
        ComponentType::F32,
        bounds(positions),
    );
    let normal = data(
        &mut root,
        bytemuck::cast_slice(normals),
        vertex,
        n,
        Type::Vec3,
        ComponentType::F32,
        None,
    );
    let joint = data(
        &mut root,
        bytemuck::cast_slice(joints),
        vertex,
        n,
        Type::Vec4,
        ComponentType::U16,
        None,
    );
    let weight = data(
        &mut root,
        bytemuck::cast_slice(weights),
        vertex,
        n,
        Type::Vec4,
        ComponentType::F32,
        None,
    );
    let index = data(
        &mut root,
        bytemuck::cast_slice(indices),
        Some(json::buffer::Target::ElementArrayBuffer),
        indices.len(),
        Type::Scalar,
        ComponentType::U32,
        None,
    );
    let flex = data(
        &mut root,
        bytemuck::cast_slice(&deltas),
        vertex,
        n,
        Type::Vec3,
        ComponentType::F32,
        bounds(&deltas),
    );
    // The joints' inverse bind matrices: the root at the origin, the elbow ELBOW up.
    let inverse_bind: Vec<[f32; 16]> = [Vec3::ZERO, Vec3::new(0.0, -ELBOW, 0.0)]
        .map(|t| bevy::math::Mat4::from_translation(t).to_cols_array())
        .to_vec();
    let inverse_bind = data(
        &mut root,
        bytemuck::cast_slice(&inverse_bind),
        None,
        2,
        Type::Mat4,
        ComponentType::F32,
        None,
    );
    // The wave: both joints turn about +z (towards the viewer) and the forearm flexes, eased,
    // sampled every 1/12 s over the 2 s loop (its first and last keys equal).
    let keys = 25;
    let times: Vec<f32> = (0..keys)
        .map(|k| 2.0 * k as f32 / (keys - 1) as f32)
        .collect();
    let ease = |t: f32| 0.5 - 0.5 * (PI * t).cos();
    let turn = |degrees: f32| -> Vec<[f32; 4]> {
        times
            .iter()
            .map(|&t| Quat::from_rotation_z(degrees.to_radians() * ease(t)).to_array())
            .collect()
    };
    let time = data(
        &mut root,
        bytemuck::cast_slice(&times),
        None,
        keys,
        Type::Scalar,
        ComponentType::F32,
        Some((vec![0.0], vec![2.0])),
    );
    let upper_turn = data(
        &mut root,
        bytemuck::cast_slice(&turn(-40.0)),
        None,
        keys,
        Type::Vec4,
        ComponentType::F32,
        None,
    );
    let fore_turn = data(
        &mut root,
        bytemuck::cast_slice(&turn(-70.0)),
        None,
        keys,
        Type::Vec4,
        ComponentType::F32,
        None,
    );
    let flexes: Vec<f32> = times.iter().map(|&t| ease(t)).collect();
    let flexing = data(
        &mut root,
        bytemuck::cast_slice(&flexes),
        None,
        keys,
        Type::Scalar,
        ComponentType::F32,
        None,
    );
    root.push(json::Buffer {
        byte_length: USize64::from(bin.len()),
        extensions: None,
        extras: Default::default(),
        name: None,
        uri: None,
    });
    let material = root.push(json::Material {
        name: Some("ArmMaterial".into()),
        pbr_metallic_roughness: json::material::PbrMetallicRoughness {
            // sRGB (0.9, 0.45, 0.1), linear.
            base_color_factor: json::material::PbrBaseColorFactor([0.787, 0.171, 0.010, 1.0]),
            metallic_factor: json::material::StrengthFactor(0.0),
            roughness_factor: json::material::StrengthFactor(0.8),
            ..Default::default()
        },
        ..Default::default()
    });
    let arm_mesh = root.push(json::Mesh {
        extensions: None,
        extras: Default::default(),
        name: Some("ArmMesh".into()),
        primitives: vec![json::mesh::Primitive {
            attributes: BTreeMap::from([
                (Valid(json::mesh::Semantic::Positions), position),
                (Valid(json::mesh::Semantic::Normals), normal),
                (Valid(json::mesh::Semantic::Joints(0)), joint),
                (Valid(json::mesh::Semantic::Weights(0)), weight),
            ]),
            extensions: None,
            extras: Default::default(),
            indices: Some(index),
            material: Some(material),
            mode: Valid(json::mesh::Mode::Triangles),
            targets: Some(vec![json::mesh::MorphTarget {
                positions: Some(flex),
                normals: None,
                tangents: None,
            }]),
        }],
        weights: Some(vec![0.0]),
    });
    // Nodes: the root "Arm" holds the joint chain and the skinned mesh (whose own transform
    // glTF ignores).
    let (arm, upper, fore, mesh_node) =
        (Index::new(0), Index::new(1), Index::new(2), Index::new(3));
    root.push(json::Node {
        name: Some("Arm".into()),
        children: Some(vec![upper, mesh_node]),
        ..Default::default()
    });
    root.push(json::Node {
        name: Some("Upper".into()),
        children: Some(vec![fore]),
        ..Default::default()
    });
    root.push(json::Node {
        name: Some("Fore".into()),
        translation: Some([0.0, ELBOW, 0.0]),
        ..Default::default()
    });
    let skin = root.push(json::Skin {
        extensions: None,
        extras: Default::default(),
        inverse_bind_matrices: Some(inverse_bind),
        joints: vec![upper, fore],
        name: Some("Arm".into()),
        skeleton: Some(upper),
    });
    root.push(json::Node {
        name: Some("ArmMesh".into()),
        mesh: Some(arm_mesh),
        skin: Some(skin),
        ..Default::default()
    });
    let sampler = |output| json::animation::Sampler {
        extensions: None,
        extras: Default::default(),
        input: time,
        interpolation: Valid(json::animation::Interpolation::Linear),
        output,
    };
    let channel = |sampler: u32, node, path| json::animation::Channel {
        sampler: Index::new(sampler),
        target: json::animation::Target {
            extensions: None,
            extras: Default::default(),
            node,
            path: Valid(path),
        },
        extensions: None,
        extras: Default::default(),
    };
    use json::animation::Property;
    root.push(json::Animation {
        extensions: None,
        extras: Default::default(),
        name: Some("Wave".into()),
        samplers: vec![sampler(upper_turn), sampler(fore_turn), sampler(flexing)],
        channels: vec![
            channel(0, upper, Property::Rotation),
            channel(1, fore, Property::Rotation),
            channel(2, mesh_node, Property::MorphTargetWeights),
        ],
    });
    let scene = root.push(json::Scene {
        extensions: None,
        extras: Default::default(),
        name: None,
        nodes: vec![arm],
    });
    root.scene = Some(scene);
    let mut json_bytes = json::serialize::to_vec(&root).expect("glTF JSON");
    while !json_bytes.len().is_multiple_of(4) {
        json_bytes.push(b' ');
    }
    let glb = gltf::binary::Glb {
        header: gltf::binary::Header {
            magic: *b"glTF",
            version: 2,
            length: (12 + 8 + json_bytes.len() + 8 + bin.len()) as u32,
        },
        json: Cow::Owned(json_bytes),
        bin: Some(Cow::Owned(bin)),
    };
    glb.to_writer(std::fs::File::create(path).expect("writable assets/"))
        .expect("GLB written");
    indices.len() / 3
}
