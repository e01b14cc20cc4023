//! GPU time per GI pass where the device writes timestamps only at pass boundaries. WebGPU's
//! `timestamp-query` has no timestamps inside command encoders, which Bevy's diagnostics
//! recorder needs, so in a browser it times nothing. There each GI pass asks
//! [`PassTimestamps::pair`] for its pass's `timestamp_writes`; after the frame the pairs are
//! resolved and read back without waiting (as the ray counters are) and published under the
//! paths Bevy's recorder uses elsewhere, `render/traced_gi/<pass>/elapsed_gpu` (ms), so that
//! overlays and tests read one path everywhere. Where the device has timestamps inside encoders
//! (native Vulkan, Metal, DX12) Bevy's recorder does it and this resource does not exist.

use std::sync::{Arc, Mutex};

use bevy::{
    diagnostic::{Diagnostic, DiagnosticMeasurement, DiagnosticPath, DiagnosticsStore},
    platform::time::Instant,
    prelude::*,
    render::{
        render_resource::{Buffer, BufferDescriptor, BufferUsages},
        renderer::{RenderDevice, RenderQueue},
        settings::WgpuFeatures,
    },
};

use super::readback::Readbacks;

/// Passes timed per frame (two timestamps each); more in a frame go untimed.
const MAX_PASSES: u32 = 32;

/// Finished pass timings, `(pass, milliseconds)`, from the render world to the main world.
#[derive(Resource, Clone, Default)]
pub struct PassTimings(Arc<Mutex<Vec<(&'static str, f64)>>>);

/// The render world's pass-boundary timestamps (only on devices that need them, see the module).
#[derive(Resource)]
pub struct PassTimestamps {
    query_set: wgpu::QuerySet,
    resolve: Buffer,
    /// This frame's timed passes, in the order of their query pairs.
    frame: Mutex<Vec<&'static str>>,
    /// Readbacks of the resolved pairs, with the passes they time (three: one may take a frame
    /// or two).
    staging: Mutex<Readbacks<Vec<&'static str>>>,
    /// Nanoseconds per timestamp tick.
    period_ns: f64,
    timings: PassTimings,
}

impl PassTimestamps {
    /// Whether a device with `features` times GI passes this way: it has timestamp queries but
    /// none inside encoders (WebGPU).
    pub fn needed(features: WgpuFeatures) -> bool {
        features.contains(WgpuFeatures::TIMESTAMP_QUERY)
            && !features.contains(WgpuFeatures::TIMESTAMP_QUERY_INSIDE_ENCODERS)
    }

    fn new(device: &RenderDevice, queue: &RenderQueue, timings: PassTimings) -> Self {
        let bytes = u64::from(MAX_PASSES) * 2 * 8;
        Self {
            query_set: device
                .wgpu_device()
                .create_query_set(&wgpu::QuerySetDescriptor {
                    label: Some("traced_gi_pass_timestamps"),
                    ty: wgpu::QueryType::Timestamp,
                    count: MAX_PASSES * 2,
                }),
            resolve: device.create_buffer(&BufferDescriptor {
                label: Some("traced_gi_pass_timestamps_resolve"),
                size: bytes,
                usage: BufferUsages::QUERY_RESOLVE | BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            }),
            frame: Mutex::new(Vec::new()),
            staging: Mutex::new(Readbacks::new(
                device,
                "traced_gi_pass_timestamps_readback",
                bytes,
                3,
            )),
            period_ns: f64::from(queue.get_timestamp_period()),
            timings,
        }
    }

    /// The query set and the first of two indices for `pass`'s timestamps this frame (`None`
    /// once the frame has 32 timed passes).
    pub fn pair(&self, pass: &'static str) -> Option<(&wgpu::QuerySet, u32)> {
        let mut frame = self.frame.lock().ok()?;
        if frame.len() as u32 >= MAX_PASSES {
            return None;
        }
        frame.push(pass);
        Some((&self.query_set, 2 * (frame.len() as u32 - 1)))
    }
}

/// Creates [`PassTimestamps`] once the device is known, where it is needed.
pub(crate) fn init_pass_timestamps(
    mut commands: Commands,
    device: Res<RenderDevice>,
    queue: Res<RenderQueue>,
    timings: Res<PassTimings>,
) {
    if PassTimestamps::needed(device.features()) {
        commands.insert_resource(PassTimestamps::new(&device, &queue, timings.clone()));
    }
}

/// After the frame: hands finished readbacks to the main world and starts reading this
/// frame's timestamps back.
pub(crate) fn resolve_pass_timestamps(
    timestamps: Option<Res<PassTimestamps>>,
    device: Res<RenderDevice>,
    queue: Res<RenderQueue>,
) {
    let Some(timestamps) = timestamps else {
        return;
    };
    let (Ok(mut frame), Ok(mut staging)) = (timestamps.frame.lock(), timestamps.staging.lock())
    else {
        return;
    };
    for (bytes, passes) in staging.arrived() {
        let ticks: &[u64] = bytemuck::cast_slice(&bytes);
        let mut timed: Vec<(&'static str, f64)> = Vec::new();
        for (pair, pass) in passes.into_iter().enumerate() {
            let (begin, end) = (ticks[2 * pair], ticks[2 * pair + 1]);
            let ms = end.saturating_sub(begin) as f64 * timestamps.period_ns / 1e6;
            // A pass that ran for several views: their sum, as one frame's cost.
            match timed.iter_mut().find(|(p, _)| *p == pass) {
                Some((_, total)) => *total += ms,
                None => timed.push((pass, ms)),
            }
        }
        if let Ok(mut out) = timestamps.timings.0.lock() {
            out.extend(timed);
        }
    }
    let passes = std::mem::take(&mut *frame);
    if passes.is_empty() {
        return;
    }
    let count = passes.len() as u32 * 2;
    let bytes = u64::from(count) * 8;
    // No free buffer (readbacks slower than frames): this frame goes untimed.
    let (query_set, resolve) = (&timestamps.query_set, &timestamps.resolve);
    staging.start(
        &device,
        &queue,
        "traced_gi_pass_timestamps_readback",
        bytes,
        passes,
        |encoder, staging| {
            encoder.resolve_query_set(query_set, 0..count, resolve, 0);
            encoder.copy_buffer_to_buffer(resolve, 0, staging, 0, bytes);
        },
    );
}

/// Main world: adds the timings that arrived to `DiagnosticsStore`.
pub(crate) fn publish_pass_timings(
    timings: Res<PassTimings>,
    store: Option<ResMut<DiagnosticsStore>>,
) {
    let (Ok(mut arrived), Some(mut store)) = (timings.0.lock(), store) else {
        return;
    };
    let time = Instant::now();
    for (pass, ms) in arrived.drain(..) {
        let path = DiagnosticPath::new(format!("render/traced_gi/{pass}/elapsed_gpu"));
        if store.get(&path).is_none() {
            store.add(Diagnostic::new(path.clone()).with_suffix("ms"));
        }
        if let Some(diagnostic) = store.get_mut(&path) {
            diagnostic.add_measurement(DiagnosticMeasurement { time, value: ms });
        }
    }
}
