//! A probe, not a check (ignored): the process's memory over 400 frames of a static Cornell box
//! at 96×54, in one of several configurations, to tell the plugin's memory growth from Bevy's
//! and the driver's (on lavapipe GPU memory is host memory). `docs/results/soak.md` has the
//! numbers.
//!
//! ```sh
//! TRACED_GI_MEMORY_MODE=gi cargo test --test memory_growth -- --ignored --nocapture
//! ```
//!
//! Modes: `bevy` (no plugin, Bevy's forward renderer), `bevy_deferred` (no plugin, Bevy's
//! deferred renderer with the prepasses GI requires), `gi_off` (the plugin, `TracedGi` with
//! `enabled: false`), `gi_direct_only` (GI's passes skipped by the `DirectOnly` view), `gi`
//! (the defaults).

use bevy::{
    camera::RenderTarget,
    core_pipeline::prepass::{DeferredPrepass, DepthPrepass, MotionVectorPrepass, NormalPrepass},
    pbr::DefaultOpaqueRendererMethod,
    prelude::*,
};
use bevy_traced_gi::{DebugView, TracedGi};
use harness::*;

#[test]
#[ignore = "a probe of memory growth: run it by hand (see the file's documentation)"]
fn memory_growth() {
    let mode = std::env::var("TRACED_GI_MEMORY_MODE").unwrap_or_else(|_| "gi".into());
    let with_gi = mode.starts_with("gi");
    let Some(mut app) = headless_app_with(None, with_gi) else {
        return;
    };
    if mode == "bevy_deferred" {
        // What the plugin sets: GI reads the G-buffer.
        app.insert_resource(DefaultOpaqueRendererMethod::deferred());
    }
    // `TRACED_GI_MEMORY_SCALE=k`: a view of 96k × 54k (does the growth follow the pixels?).
    let scale: u32 = std::env::var("TRACED_GI_MEMORY_SCALE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let target = hdr_target(&mut app, UVec2::new(96, 54) * scale.max(1));
    let camera = harness::cornell::spawn_cornell_view(
        app.world_mut(),
        (linear_hdr_camera(), RenderTarget::Image(target.into())),
    );
    let mut entity = app.world_mut().entity_mut(camera);
    match mode.as_str() {
        "bevy" => {}
        "bevy_deferred" => {
            entity.insert((
                DepthPrepass,
                NormalPrepass,
                MotionVectorPrepass,
                DeferredPrepass,
            ));
        }
        "gi_off" => {
            entity.insert(TracedGi {
                enabled: false,
                ..default()
            });
        }
        "gi_direct_only" => {
            entity.insert(TracedGi {
                debug_view: DebugView::DirectOnly,
                ..default()
            });
        }
        "gi" => {
            entity.insert(TracedGi::default());
        }
        other => panic!("unknown mode {other}"),
    }
    let mut series = Vec::new();
    for _ in 0..4 {
        for _ in 0..100 {
            app.update();
        }
        series.push(resident_bytes() >> 20);
    }
    eprintln!(
        "memory growth, mode {mode}, scale {scale}: RSS after each 100 frames (MiB): {series:?}"
    );
}
