//! Each pass family's storage needs are counted from the layouts its pipelines are made of, and
//! that count decides whether an adapter can run it: an adapter with fewer storage buffers than
//! the reference binds is refused before a pipeline fails to build (the old hand-kept check said
//! six for every pass; the reference and the far trace bind eight). Not tested in an app: Bevy's own GPU
//! preprocessing needs eight storage buffers per stage, so a device limited to seven fails
//! before GI does.

use bevy::{
    prelude::*,
    render::{render_resource::ShaderStages, settings::WgpuLimits},
};
use bevy_traced_gi::{
    gi::{
        composite::CompositePipeline,
        far_trace::{FarTracePipeline, UnresolvedTracePipeline},
        filter::{FarFilterPipelines, spatiotemporal::SpatiotemporalPipelines},
        near_field::{hbao::HbaoPipeline, ray_traced::RayTracedAoPipeline},
        world_cache::WorldCachePipeline,
    },
    reference::ReferencePipeline,
    render::{pass::StorageNeeds, specialization::SceneFeatures},
    scene::GpuScene,
};

fn needs(buffers: u32, textures: u32) -> StorageNeeds {
    StorageNeeds { buffers, textures }
}

#[test]
fn each_familys_needs_match_its_layouts() {
    let scene = || GpuScene::default().layout;
    let far_trace = FarTracePipeline::template(scene(), Handle::default());
    let unresolved = UnresolvedTracePipeline::template(scene(), Handle::default());
    let reference = ReferencePipeline::template(scene(), Handle::default());
    let world_cache = WorldCachePipeline::template(scene(), Handle::default(), "update");
    // Common group: the light list. Scene: 4 (ray-traced AO binds nothing else). Far trace: ray
    // counters, emitters, the world cache. World cache: ray counters, its cells. Reference:
    // accumulation, emitters, ray counters. Each compute pass writes one storage texture but the
    // near field's, which write two (the AO and its history), and the spatiotemporal filter's
    // temporal pass, which writes three (its output and two histories; WebGPU allows 4); its
    // upsample counts the unresolved pixels in a storage buffer and lists them in a storage
    // texture, which the far trace of those pixels reads as a plain texture (its stage has 8
    // storage buffers already), counts their dispatch's workgroups in another and lists its
    // edge pixels and their dispatch's workgroups in two more.
    let families = [
        ("hbao", HbaoPipeline::storage_needs(), needs(1, 2)),
        (
            "ray-traced AO",
            RayTracedAoPipeline::storage_needs(scene()),
            needs(5, 2),
        ),
        ("far trace", far_trace.storage_needs(), needs(8, 1)),
        (
            "unresolved pixels' trace",
            unresolved.storage_needs(),
            needs(8, 1),
        ),
        ("world cache", world_cache.storage_needs(), needs(7, 0)),
        ("filter", FarFilterPipelines::storage_needs(), needs(1, 1)),
        (
            "spatiotemporal filter",
            SpatiotemporalPipelines::storage_needs(),
            needs(5, 3),
        ),
        ("composite", CompositePipeline::storage_needs(), needs(1, 0)),
        ("reference", reference.storage_needs(), needs(8, 1)),
    ];
    for (name, counted, expected) in families {
        assert_eq!(counted, expected, "{name}");
    }
    // The trace templates count what their pipelines bind: the descriptor's own layouts.
    for template in [&far_trace, &unresolved, &reference, &world_cache] {
        let layouts = template
            .descriptor(SceneFeatures::GENERAL, Vec::new())
            .layout;
        assert_eq!(
            StorageNeeds::of(&layouts, ShaderStages::COMPUTE),
            template.storage_needs(),
            "{}",
            template.label
        );
    }
}

#[test]
fn adapters_are_refused_by_what_each_family_needs() {
    let scene = GpuScene::default().layout;
    let far_trace = FarTracePipeline::template(scene.clone(), Handle::default()).storage_needs();
    let reference = ReferencePipeline::template(scene, Handle::default()).storage_needs();
    let with_buffers = |n| WgpuLimits {
        max_storage_buffers_per_shader_stage: n,
        ..WgpuLimits::default()
    };
    // WebGPU's default (8 buffers, 4 textures) runs everything.
    assert!(far_trace.refusal(&WgpuLimits::default()).is_none());
    assert!(
        SpatiotemporalPipelines::storage_needs()
            .refusal(&WgpuLimits::default())
            .is_none()
    );
    assert!(reference.refusal(&WgpuLimits::default()).is_none());
    // Seven: the far trace (its world cache is the eighth) and the reference are refused.
    for family in [far_trace, reference] {
        let refusal = family.refusal(&with_buffers(7)).expect("refused");
        assert!(refusal.contains("needs 8 storage buffers"), "{refusal}");
    }
    // WebGL 2 has no storage buffers: nothing traces.
    assert!(
        far_trace
            .refusal(&WgpuLimits::downlevel_webgl2_defaults())
            .is_some()
    );
}
