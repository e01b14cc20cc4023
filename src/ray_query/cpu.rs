//! Ray queries on the CPU: the algorithm of `shaders/scene/traversal.wgsl`, step for step, in Rust, so
//! every GPU result has an independent check (`tests/ray_query_parity.rs`).

use bevy::math::{Affine3A, IVec3, Vec2, Vec3};

use super::{Ray, RayHit};
use crate::scene::{
    bvh::{Blas, GpuBvhNode, GpuMaterial, SceneBvh, TRAVERSAL_STACK_SIZE, decode_normal},
    layout::affine_rows,
};

/// Box far planes are pushed out by 2·gamma(3) so rounding cannot lose rays through exact box
/// corners and edges (PBRT 4, 6.8.2). gamma(3) = 3u / (1 - 3u), u = 2^-24.
const BOX_FAR_PAD: f32 = 1.000_000_4;
/// Stand-in for 1/0 on axes the ray does not move along: finite, so 0·(1/d) never makes a NaN.
const HUGE_INV_DIR: f32 = 1e30;

/// A hit in BVH order, before mapping to source triangles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct BvhHit {
    pub t: f32,
    pub instance: u32,
    pub bvh_triangle: u32,
    pub barycentrics: Vec2,
}

/// What the watertight test precomputes per ray (Woop, Benthin, Wald, JCGT 2013).
#[derive(Clone)]
struct WatertightRay {
    origin: Vec3,
    kx: usize,
    ky: usize,
    kz: usize,
    shear: Vec3,
}

fn max_axis(v: Vec3) -> usize {
    if v.x >= v.y && v.x >= v.z {
        0
    } else if v.y >= v.z {
        1
    } else {
        2
    }
}

impl WatertightRay {
    fn new(ray: &Ray) -> Self {
        let d = ray.direction;
        let kz = max_axis(d.abs());
        let mut kx = (kz + 1) % 3;
        let mut ky = (kx + 1) % 3;
        if d[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        let shear = Vec3::new(d[kx] / d[kz], d[ky] / d[kz], 1.0 / d[kz]);
        Self {
            origin: ray.origin,
            kx,
            ky,
            kz,
            shear,
        }
    }

    fn project(&self, p: Vec3) -> Vec2 {
        Vec2::new(
            p[self.kx] - self.shear.x * p[self.kz],
            p[self.ky] - self.shear.y * p[self.kz],
        )
    }
}

/// 2D edge function p × q, computed from the lexicographically smaller point first so both
/// triangles sharing an edge get exact negatives (see `edge_function` in the WGSL).
fn edge_function(p: Vec2, q: Vec2) -> f32 {
    if p.x < q.x || (p.x == q.x && p.y < q.y) {
        p.x * q.y - p.y * q.x
    } else {
        -(q.x * p.y - q.y * p.x)
    }
}

/// Watertight ray/triangle test: `(t, barycentrics of b and c)` for a hit in (tmin, tmax).
fn intersect_triangle(
    ray: &WatertightRay,
    [a, b, c]: [Vec3; 3],
    tmin: f32,
    tmax: f32,
) -> Option<(f32, Vec2)> {
    let (a, b, c) = (a - ray.origin, b - ray.origin, c - ray.origin);
    let (a2, b2, c2) = (ray.project(a), ray.project(b), ray.project(c));
    let u = edge_function(c2, b2);
    let v = edge_function(a2, c2);
    let w = edge_function(b2, a2);
    if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
        return None;
    }
    let det = u + v + w;
    if det == 0.0 {
        return None;
    }
    let sz = ray.shear.z;
    let depth = u * (sz * a[ray.kz]) + v * (sz * b[ray.kz]) + w * (sz * c[ray.kz]);
    let t = depth / det;
    if !(t > tmin && t < tmax) {
        return None;
    }
    Some((t, Vec2::new(v / det, w / det)))
}

/// Slab test: the entry distance, or `None` when the box is missed within [tmin, tmax].
fn intersect_box(
    node: &GpuBvhNode,
    origin: Vec3,
    inv_dir: Vec3,
    tmin: f32,
    tmax: f32,
) -> Option<f32> {
    let t0 = (Vec3::from(node.min) - origin) * inv_dir;
    let t1 = (Vec3::from(node.max) - origin) * inv_dir;
    let near = t0.min(t1);
    let far = t0.max(t1);
    let t_near = near.x.max(near.y).max(near.z.max(tmin));
    let t_far = far.x.min(far.y).min(far.z) * BOX_FAR_PAD;
    (t_near <= t_far.min(tmax)).then_some(t_near)
}

fn safe_inverse(d: f32) -> f32 {
    if d.abs() < 1e-30 {
        if d.is_sign_negative() {
            -HUGE_INV_DIR
        } else {
            HUGE_INV_DIR
        }
    } else {
        1.0 / d
    }
}

/// The ray in the space being traversed: the world's in the TLAS, an instance's in a BLAS.
#[derive(Clone)]
struct SpaceRay {
    origin: Vec3,
    inv_dir: Vec3,
    watertight: WatertightRay,
}

impl SpaceRay {
    fn new(ray: &Ray) -> Self {
        Self {
            origin: ray.origin,
            inv_dir: ray.direction.to_array().map(safe_inverse).into(),
            watertight: WatertightRay::new(ray),
        }
    }
}

/// Walks the TLAS and, from each instance it reaches, that instance's BLAS with the ray in
/// object space (not normalised, so t stays the world's), nearest child first, on one stack:
/// exactly as `traverse` in `shaders/scene/traversal.wgsl`.
pub(crate) fn traverse(bvh: &SceneBvh, ray: &Ray, any_hit: bool) -> Option<BvhHit> {
    if ray.direction == Vec3::ZERO {
        return None;
    }
    let world = SpaceRay::new(ray);
    let mut space = SpaceRay::new(ray);
    let mut best: Option<BvhHit> = None;
    let mut t_max = ray.tmax;
    let mut stack = [0u32; TRAVERSAL_STACK_SIZE];
    let mut stack_size = 0;
    let mut node_index = 0u32;
    // The BLAS being walked: its instance, the stack size when it was entered, and whether
    // its triangles are alpha-tested.
    let mut blas: Option<(u32, &Blas, usize, bool)> = None;
    loop {
        let nodes: &[GpuBvhNode] = match blas {
            Some((_, b, _, _)) => &b.nodes,
            None => &bvh.tlas,
        };
        let node = &nodes[node_index as usize];
        if node.prim_count == 0 {
            let left = node.first_index;
            let right = left + 1;
            let t_left = intersect_box(
                &nodes[left as usize],
                space.origin,
                space.inv_dir,
                ray.tmin,
                t_max,
            );
            let t_right = intersect_box(
                &nodes[right as usize],
                space.origin,
                space.inv_dir,
                ray.tmin,
                t_max,
            );
            match (t_left, t_right) {
                (Some(l), Some(r)) => {
                    let (near, far) = if l <= r { (left, right) } else { (right, left) };
                    node_index = near;
                    stack[stack_size] = far;
                    stack_size += 1;
                    continue;
                }
                (Some(_), None) => {
                    node_index = left;
                    continue;
                }
                (None, Some(_)) => {
                    node_index = right;
                    continue;
                }
                (None, None) => {}
            }
        } else if let Some((instance, b, _, masked)) = blas {
            for triangle in node.first_index..node.first_index + node.prim_count {
                let vertices = b.triangles[triangle as usize].vertices.map(Vec3::from);
                if let Some((t, barycentrics)) =
                    intersect_triangle(&space.watertight, vertices, ray.tmin, t_max)
                {
                    if masked && bvh.passes_through(instance, b, triangle, barycentrics) {
                        continue;
                    }
                    t_max = t;
                    best = Some(BvhHit {
                        t,
                        instance,
                        bvh_triangle: triangle,
                        barycentrics,
                    });
                    if any_hit {
                        return best;
                    }
                }
            }
        } else {
            // A TLAS leaf: enter its instance's BLAS at the root, the ray in object space.
            let instance = node.first_index;
            let placed = &bvh.instances[instance as usize];
            let object_ray = Ray {
                origin: transform_point(&placed.object_from_world, ray.origin),
                direction: transform_vector(&placed.object_from_world, ray.direction),
                ..*ray
            };
            space = SpaceRay::new(&object_ray);
            blas = Some((
                instance,
                &bvh.blases[placed.blas as usize],
                stack_size,
                bvh.instance_masked(instance as usize),
            ));
            node_index = 0;
            continue;
        }
        if let Some((_, _, base, _)) = blas
            && stack_size == base
        {
            // The BLAS is done: back to the world's ray and the TLAS.
            blas = None;
            // (The world's watertight set-up is never used: the TLAS tests no triangle.)
            space = world.clone();
        }
        if stack_size == 0 {
            return best;
        }
        stack_size -= 1;
        node_index = stack[stack_size];
    }
}

/// `m · (p, 1)` row by row, as `transform_point` in the WGSL.
fn transform_point(m: &Affine3A, p: Vec3) -> Vec3 {
    let rows = affine_rows(m);
    Vec3::from(rows.map(|r| r[0] * p.x + r[1] * p.y + r[2] * p.z + r[3]))
}

/// `m · (d, 0)` row by row, as `transform_vector` in the WGSL.
fn transform_vector(m: &Affine3A, d: Vec3) -> Vec3 {
    let rows = affine_rows(m);
    Vec3::from(rows.map(|r| r[0] * d.x + r[1] * d.y + r[2] * d.z))
}

impl SceneBvh {
    /// The closest hit in (`ray.tmin`, `ray.tmax`) on the CPU, with the same semantics as the GPU.
    pub fn closest_hit(&self, ray: &Ray) -> Option<RayHit> {
        traverse(self, ray, false).map(|h| self.to_ray_hit(h))
    }

    /// Whether anything lies in (`ray.tmin`, `ray.tmax`), on the CPU (a shadow-ray query).
    pub fn any_hit(&self, ray: &Ray) -> bool {
        traverse(self, ray, true).is_some()
    }

    pub(crate) fn to_ray_hit(&self, hit: BvhHit) -> RayHit {
        RayHit {
            t: hit.t,
            triangle: self.blas_of(hit.instance).source_triangle[hit.bvh_triangle as usize],
            barycentrics: hit.barycentrics,
            bvh_triangle: hit.bvh_triangle,
            instance: hit.instance,
        }
    }

    /// The hit triangle's vertices in world space.
    pub fn hit_triangle(&self, hit: &RayHit) -> [Vec3; 3] {
        let instance = &self.instances[hit.instance as usize];
        self.blas_of(hit.instance).triangles[hit.bvh_triangle as usize]
            .vertices
            .map(|v| transform_point(&instance.world_from_object, Vec3::from(v)))
    }

    /// The hit point from its barycentrics in object space, then placed in the world: more
    /// precise than `origin + t * direction`.
    pub fn hit_position(&self, hit: &RayHit) -> Vec3 {
        let [a, b, c] = self.blas_of(hit.instance).triangles[hit.bvh_triangle as usize]
            .vertices
            .map(Vec3::from);
        let p = a + hit.barycentrics.x * (b - a) + hit.barycentrics.y * (c - a);
        transform_point(&self.instances[hit.instance as usize].world_from_object, p)
    }

    /// A ray leaving `hit` along `direction`, from the hit point moved off the surface (with
    /// [`offset_ray_origin`]) to the side `direction` points to; `tmin = 0`. Same as
    /// `continue_ray` in `shaders/scene/traversal.wgsl`.
    pub fn continue_ray(&self, hit: &RayHit, direction: Vec3, tmax: f32) -> Ray {
        let n = self.hit_geometric_normal(hit);
        let side = if n.dot(direction) >= 0.0 { 1.0 } else { -1.0 };
        Ray {
            origin: offset_ray_origin(self.hit_position(hit), side * n),
            tmin: 0.0,
            direction,
            tmax,
        }
    }

    /// Traces `ray`, then from its hit a ray along `next.direction` (up to `next.tmax`) with
    /// [`SceneBvh::continue_ray`]; `next.origin` is ignored.
    pub fn bounce_hit(&self, ray: &Ray, next: &Ray) -> (Option<RayHit>, Option<RayHit>) {
        let first = self.closest_hit(ray);
        let second =
            first.and_then(|h| self.closest_hit(&self.continue_ray(&h, next.direction, next.tmax)));
        (first, second)
    }

    /// Unit normal of the hit triangle's plane in world space: the object-space
    /// counter-clockwise normal, by the inverse transpose (a mirroring instance keeps the side
    /// its mesh's normals are on).
    pub fn hit_geometric_normal(&self, hit: &RayHit) -> Vec3 {
        let [a, b, c] = self.blas_of(hit.instance).triangles[hit.bvh_triangle as usize]
            .vertices
            .map(Vec3::from);
        self.instances[hit.instance as usize].normal_to_world((b - a).cross(c - a))
    }

    /// The interpolated vertex normal at `hit`, in world space.
    pub fn hit_shading_normal(&self, hit: &RayHit) -> Vec3 {
        let s = &self.blas_of(hit.instance).shading[hit.bvh_triangle as usize];
        let w = Vec3::new(
            1.0 - hit.barycentrics.x - hit.barycentrics.y,
            hit.barycentrics.x,
            hit.barycentrics.y,
        );
        let n: Vec3 = (0..3).map(|i| w[i] * decode_normal(s.normals[i])).sum();
        self.instances[hit.instance as usize].normal_to_world(n)
    }

    /// The material of the hit triangle.
    pub fn hit_material(&self, hit: &RayHit) -> &GpuMaterial {
        let s = &self.blas_of(hit.instance).shading[hit.bvh_triangle as usize];
        &self.materials[(self.instances[hit.instance as usize].material_base + s.material) as usize]
    }

    /// The material's texture coordinates at `hit` (its `uv_transform` applied).
    pub fn hit_uv(&self, hit: &RayHit) -> Vec2 {
        let s = &self.blas_of(hit.instance).shading[hit.bvh_triangle as usize];
        let uv = s.uv_at(hit.barycentrics);
        Vec2::from(self.hit_material(hit).transform_uv(uv.to_array()))
    }

    /// Diffuse albedo at `hit`: base colour × its texture there × (1 − metallic), as
    /// `hit_albedo` in `shaders/render/hit_shading.wgsl`.
    pub fn hit_albedo(&self, hit: &RayHit) -> Vec3 {
        let m = self.hit_material(hit);
        let texture = self.textures.sample(m.base_color_texture, self.hit_uv(hit));
        Vec3::from(m.base_color) * texture.truncate() * (1.0 - m.metallic)
    }

    /// Emitted radiance at `hit` before exposure: `emissive` × its texture there.
    pub fn hit_emissive(&self, hit: &RayHit) -> Vec3 {
        let m = self.hit_material(hit);
        let texture = self.textures.sample(m.emissive_texture, self.hit_uv(hit));
        Vec3::from(m.emissive) * texture.truncate()
    }

    /// Whether a ray passes through triangle `triangle` of BLAS `blas` under `instance` at
    /// `barycentrics`: its material is alpha-masked and its alpha there is below the cutoff
    /// (as `passes_through` in the WGSL).
    fn passes_through(
        &self,
        instance: u32,
        blas: &Blas,
        triangle: u32,
        barycentrics: Vec2,
    ) -> bool {
        let s = &blas.shading[triangle as usize];
        let Some(m) = self
            .materials
            .get((self.instances[instance as usize].material_base + s.material) as usize)
        else {
            return false;
        };
        if !m.masked() {
            return false;
        }
        let uv = Vec2::from(m.transform_uv(s.uv_at(barycentrics).to_array()));
        m.alpha * self.textures.alpha(m.base_color_texture, uv) < m.alpha_cutoff
    }
}

/// Moves a point off a surface along the geometric normal `n` (pointing to the side the new ray
/// leaves on) by a few ulps of its coordinates, so a new ray with `tmin = 0` cannot hit the
/// surface it starts on at any scale (Wächter & Binder, Ray Tracing Gems ch. 6). Same as
/// `offset_ray_origin` in `shaders/scene/traversal.wgsl`.
pub fn offset_ray_origin(p: Vec3, n: Vec3) -> Vec3 {
    // Near the origin ulps are tiny: move by a fixed distance instead.
    const ORIGIN: f32 = 1.0 / 32.0;
    const FLOAT_SCALE: f32 = 1.0 / 65536.0;
    const INT_SCALE: f32 = 256.0;
    let of_i = (INT_SCALE * n).as_ivec3();
    let offset = |p: f32, of: i32, n: f32| {
        if p.abs() < ORIGIN {
            p + FLOAT_SCALE * n
        } else {
            let of = if p < 0.0 { -of } else { of };
            f32::from_bits((p.to_bits() as i32).wrapping_add(of) as u32)
        }
    };
    let IVec3 { x, y, z } = of_i;
    Vec3::new(
        offset(p.x, x, n.x),
        offset(p.y, y, n.y),
        offset(p.z, z, n.z),
    )
}
