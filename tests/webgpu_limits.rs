//! WebGPU's default limits, checked natively: every pipeline the plugin makes is created and run
//! on a device Bevy opens with exactly `WgpuLimits::default()` (WebGPU's defaults: 8 storage
//! buffers and 4 storage textures per stage, 256 invocations per workgroup, 16 KiB of workgroup
//! memory, 4 bind groups, no push constants) and no native-only feature (so storage textures
//! may only have WebGPU's formats and no float32 texture is filtered), and any render error wgpu
//! reports fails the test. Two deliberately oversized pipelines made the same way (9 storage
//! buffers; 512 invocations per workgroup) are refused, so the check itself can fail.
//!
//! The device has WebGPU's `timestamp-query`, which writes timestamps only at pass boundaries
//! (Bevy's recorder needs them inside encoders): every pass's GPU time must still arrive under
//! `render/traced_gi/<pass>/elapsed_gpu`, as it does in a browser.

use std::collections::BTreeSet;

use bevy::{
    asset::AssetPlugin,
    diagnostic::{DiagnosticPath, DiagnosticsStore},
    prelude::*,
    render::{
        RenderApp,
        error_handler::{RenderErrorHandler, RenderErrorPolicy},
        render_resource::{
            BindGroupLayoutDescriptor, BindGroupLayoutEntry, BindingType, BufferBindingType,
            CachedComputePipelineId, CachedPipelineState, ComputePipelineDescriptor, PipelineCache,
            PipelineDescriptor, ShaderStages,
        },
        renderer::RenderDevice,
        settings::{WgpuFeatures, WgpuLimits, WgpuSettings, WgpuSettingsPriority},
    },
    shader::Shader,
};
use bevy_traced_gi::{
    DebugView, FarFilter, NearFieldOcclusion, NearFieldSettings, TracedGi, TracedGiReference,
    render::{pass_timing::PassTimestamps, stats::TracedGiStats},
};
use harness::{
    feature_scene::{ALL, spawn_scene},
    hdr_target, spawn_gi_camera,
};

/// Render errors wgpu reported (the handler below keeps rendering so every one is seen).
#[derive(Resource, Default)]
struct RenderErrors(Vec<String>);

/// Bevy on a device with WebGPU's defaults and no optional features, recording render errors.
fn webgpu_app() -> Option<App> {
    let settings = WgpuSettings {
        // Ask for these limits and features, not the adapter's.
        priority: WgpuSettingsPriority::WebGPU,
        // WebGPU's optional `timestamp-query`: timestamps at pass boundaries only.
        features: WgpuFeatures::TIMESTAMP_QUERY,
        limits: WgpuLimits::default(),
        constrained_limits: Some(WgpuLimits::default()),
        ..default()
    };
    let mut app = harness::headless_app_on(settings, true, AssetPlugin::default())?;
    app.init_resource::<RenderErrors>()
        .insert_resource(RenderErrorHandler(|error, main_world, _| {
            main_world
                .resource_mut::<RenderErrors>()
                .0
                .push(format!("{:?}: {}", error.ty, error.description));
            RenderErrorPolicy::Ignore
        }));
    Some(app)
}

/// Pipelines in the render world's cache that failed to build, with why.
fn failed_pipelines(app: &mut App) -> Vec<String> {
    let render = app.sub_app(RenderApp).world();
    render
        .resource::<PipelineCache>()
        .pipelines()
        .filter_map(|p| match &p.state {
            CachedPipelineState::Err(e) => Some(format!("{}: {e}", label(&p.descriptor))),
            _ => None,
        })
        .collect()
}

fn label(descriptor: &PipelineDescriptor) -> String {
    match descriptor {
        PipelineDescriptor::RenderPipelineDescriptor(d) => format!("{:?}", d.label),
        PipelineDescriptor::ComputePipelineDescriptor(d) => format!("{:?}", d.label),
    }
}

#[test]
fn every_pipeline_fits_webgpus_default_limits() {
    let Some(mut app) = webgpu_app() else {
        return;
    };
    {
        let limits = app
            .sub_app(RenderApp)
            .world()
            .resource::<RenderDevice>()
            .limits();
        assert_eq!(
            limits.max_storage_buffers_per_shader_stage, 8,
            "the device has WebGPU's limits"
        );
        assert_eq!(limits.max_compute_invocations_per_workgroup, 256);
    }
    // A scene with every feature (lights of each kind, shadows, emission, sky), seen by cameras
    // that between them use every pass family and variant: both near fields, the three far
    // filters, every debug view, the reference, specialised and general far traces.
    spawn_scene(app.world_mut(), ALL);
    let at = Transform::from_xyz(0.0, 3.0, 6.0).looking_at(Vec3::new(0.0, 0.5, 0.0), Vec3::Y);
    let size = UVec2::new(64, 36);
    let configurations = [
        TracedGi::default(),
        TracedGi {
            filter: FarFilter::MipBlur,
            near_field: NearFieldSettings {
                occlusion: NearFieldOcclusion::RayTraced { rays_per_pixel: 2 },
                ..default()
            },
            ..default()
        },
        TracedGi {
            filter: FarFilter::None,
            specialize: false,
            ..default()
        },
    ];
    let mut cameras = Vec::new();
    for gi in configurations {
        let target = hdr_target(&mut app, size);
        cameras.push(spawn_gi_camera(app.world_mut(), &target, gi, at));
    }
    let target = hdr_target(&mut app, size);
    let reference = spawn_gi_camera(app.world_mut(), &target, TracedGi::default(), at);
    app.world_mut()
        .entity_mut(reference)
        .insert(TracedGiReference::default());

    let mut ran = BTreeSet::new();
    for view in DebugView::ALL {
        for &camera in &cameras {
            app.world_mut()
                .get_mut::<TracedGi>(camera)
                .unwrap()
                .debug_view = view;
        }
        for _ in 0..3 {
            app.update();
            let frame = app.world().resource::<TracedGiStats>().last_frame();
            for &camera in cameras.iter().chain([&reference]) {
                ran.extend(frame.passes_run(camera));
            }
        }
    }
    let errors = &app.world().resource::<RenderErrors>().0;
    assert!(
        errors.is_empty(),
        "render errors under WebGPU's limits: {errors:#?}"
    );
    let failed = failed_pipelines(&mut app);
    assert!(failed.is_empty(), "pipelines that failed: {failed:#?}");
    eprintln!("passes run under WebGPU's limits: {ran:?}");
    for pass in [
        "hbao",
        "ray_traced_ao",
        "far_trace",
        "far_filter",
        "far_trace_unresolved",
        "composite",
        "reference",
    ] {
        assert!(ran.contains(pass), "{pass} never ran: {ran:?}");
        let path = DiagnosticPath::new(format!("render/traced_gi/{pass}/elapsed_gpu"));
        let ms = app
            .world()
            .resource::<DiagnosticsStore>()
            .get(&path)
            .and_then(|d| d.value());
        eprintln!("{pass}: {ms:?} ms GPU");
        assert!(
            ms.is_some_and(|ms| ms > 0.0),
            "no GPU time for {pass} from pass-boundary timestamps"
        );
    }
    assert!(
        app.sub_app(RenderApp)
            .world()
            .contains_resource::<PassTimestamps>(),
        "a device without timestamps inside encoders times passes at their boundaries"
    );

    // The control: pipelines over the limits, made the same way, are refused.
    let storage_buffers = |count: u32| {
        (0..count)
            .map(|binding| BindGroupLayoutEntry {
                binding,
                visibility: ShaderStages::COMPUTE,
                ty: BindingType::Buffer {
                    ty: BufferBindingType::Storage { read_only: false },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            })
            .collect::<Vec<_>>()
    };
    let bindings = (0..9)
        .map(|i| format!("@group(0) @binding({i}) var<storage, read_write> b{i}: array<u32>;"))
        .collect::<Vec<_>>()
        .join("\n");
    let uses = (0..9)
        .map(|i| format!("b{i}[id.x] = {i}u;"))
        .collect::<Vec<_>>()
        .join(" ");
    let oversized = [
        (
            "nine storage buffers",
            format!(
                "{bindings}\n@compute @workgroup_size(64) fn main(@builtin(global_invocation_id) id: vec3<u32>) {{ {uses} }}"
            ),
            9,
        ),
        (
            "512 invocations per workgroup",
            "@group(0) @binding(0) var<storage, read_write> b0: array<u32>;\n\
             @compute @workgroup_size(512) fn main(@builtin(global_invocation_id) id: vec3<u32>) { b0[id.x] = 1u; }"
                .to_string(),
            1,
        ),
    ];
    for (what, source, buffers) in oversized {
        let shader = app
            .world_mut()
            .resource_mut::<Assets<Shader>>()
            .add(Shader::from_wgsl(source, format!("oversized/{what}.wgsl")));
        let id: CachedComputePipelineId = app
            .sub_app(RenderApp)
            .world()
            .resource::<PipelineCache>()
            .queue_compute_pipeline(ComputePipelineDescriptor {
                label: Some(what.into()),
                layout: vec![BindGroupLayoutDescriptor::new(
                    what,
                    &storage_buffers(buffers),
                )],
                shader,
                entry_point: Some("main".into()),
                ..default()
            });
        app.world_mut().resource_mut::<RenderErrors>().0.clear();
        for _ in 0..3 {
            app.update();
        }
        let state_failed = matches!(
            app.sub_app(RenderApp)
                .world()
                .resource::<PipelineCache>()
                .get_compute_pipeline_state(id),
            CachedPipelineState::Err(_)
        );
        let errors = &app.world().resource::<RenderErrors>().0;
        eprintln!("{what}: pipeline failed {state_failed}, render errors {errors:?}");
        assert!(
            state_failed || !errors.is_empty(),
            "a pipeline with {what} was accepted under WebGPU's limits"
        );
    }
}
