//! The near field's temporal accumulation: each pass averages its per-frame estimate (HBAO's
//! slices turned each frame, the rays' sequence advanced) into a per-pixel history, reprojected
//! through Bevy's motion vectors and kept where its depth is the pixel's
//! (`accumulate` in `shaders/gi/near_field/params.wgsl`). A few slices or rays a frame give the
//! noise of 16 frames' worth while the AO stays per pixel, which is what the composite takes
//! from it (the detail under the trace's resolution).

use bevy::{
    diagnostic::FrameCount,
    prelude::*,
    render::{camera::ExtractedCamera, renderer::RenderDevice},
};

use crate::{
    NearFieldSettings,
    render::{
        specialization::ViewFeatures,
        textures::{HistoryTextures, NEAR_FIELD_HISTORY_FORMAT},
        view::ExtractedTracedGi,
    },
};

/// A view's near-field history (render world, kept across frames while its near field runs).
#[derive(Component)]
pub struct NearFieldHistory {
    /// View pixels the textures were made for.
    size: UVec2,
    /// The settings it was accumulated with: another radius, strength or occlusion starts over.
    made_for: NearFieldSettings,
    /// The frame it was last written in: after a frame without it, it starts over.
    frame: u32,
    /// Last frame's history and this frame's.
    pub textures: HistoryTextures,
}

/// Keeps each near-field view's [`NearFieldHistory`]: made (or remade, so zero: no history)
/// for its size and settings, or after a frame it skipped, and swapped; dropped from views
/// whose near field does not run.
#[allow(clippy::type_complexity)]
pub fn prepare_near_field_history(
    mut commands: Commands,
    mut views: Query<(
        Entity,
        &ExtractedTracedGi,
        &ExtractedCamera,
        &ViewFeatures,
        Option<&mut NearFieldHistory>,
    )>,
    stale: Query<Entity, (With<NearFieldHistory>, Without<ExtractedTracedGi>)>,
    frame: Res<FrameCount>,
    device: Res<RenderDevice>,
) {
    for entity in &stale {
        commands.entity(entity).remove::<NearFieldHistory>();
    }
    for (entity, gi, camera, features, history) in &mut views {
        // Where the pass runs: at strength 0 only the general pipelines run it (for comparison;
        // the composite takes visibility 1 then).
        let (Some(size), true) = (camera.physical_viewport_size, features.near_field) else {
            if history.is_some() {
                commands.entity(entity).remove::<NearFieldHistory>();
            }
            continue;
        };
        let made_for = gi.settings.near_field;
        match history {
            Some(mut h)
                if h.size == size
                    && h.made_for == made_for
                    && h.frame.wrapping_add(1) == frame.0 =>
            {
                h.textures.swap();
                h.frame = frame.0;
            }
            _ => {
                commands.entity(entity).insert(NearFieldHistory {
                    size,
                    made_for,
                    frame: frame.0,
                    textures: HistoryTextures::new(
                        &device,
                        "traced_gi_near_field_history",
                        size,
                        NEAR_FIELD_HISTORY_FORMAT,
                    ),
                });
            }
        }
    }
}
