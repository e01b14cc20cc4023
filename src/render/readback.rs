//! Reading GPU results back without waiting: a few staging buffers, each copied into after a
//! frame and mapped asynchronously; a later frame takes what has arrived. What the ray counters
//! ([`super::stats`]) and the pass-boundary timestamps ([`super::pass_timing`]) read back.

use std::sync::{
    Arc,
    atomic::{AtomicU8, Ordering},
};

use bevy::render::{
    render_resource::{Buffer, BufferDescriptor, BufferUsages, CommandEncoderDescriptor, MapMode},
    renderer::{RenderDevice, RenderQueue},
};

const WAITING: u8 = 0;
const MAPPED: u8 = 1;
const FAILED: u8 = 2;

/// One staging buffer; `T` says what its bytes are (e.g. the passes whose timestamps they hold).
struct Staging<T> {
    buffer: Buffer,
    state: Arc<AtomicU8>,
    /// While a readback is in flight: its byte count and what it is of.
    in_flight: Option<(u64, T)>,
}

/// A few staging buffers of `size` bytes (a readback may take a frame or two).
pub(crate) struct Readbacks<T> {
    staging: Vec<Staging<T>>,
}

impl<T> Readbacks<T> {
    pub(crate) fn new(device: &RenderDevice, label: &'static str, size: u64, count: usize) -> Self {
        Self {
            staging: (0..count)
                .map(|_| Staging {
                    buffer: device.create_buffer(&BufferDescriptor {
                        label: Some(label),
                        size,
                        usage: BufferUsages::MAP_READ | BufferUsages::COPY_DST,
                        mapped_at_creation: false,
                    }),
                    state: Arc::new(AtomicU8::new(WAITING)),
                    in_flight: None,
                })
                .collect(),
        }
    }

    /// The readbacks that have arrived, with what they are of (a failed one is dropped); their
    /// buffers are free again.
    pub(crate) fn arrived(&mut self) -> Vec<(Vec<u8>, T)> {
        let mut out = Vec::new();
        for staging in &mut self.staging {
            let Some((bytes, _)) = staging.in_flight else {
                continue;
            };
            match staging.state.load(Ordering::Acquire) {
                MAPPED => {
                    let data = staging.buffer.slice(..bytes).get_mapped_range().to_vec();
                    staging.buffer.unmap();
                    if let Some((_, of)) = staging.in_flight.take() {
                        out.push((data, of));
                    }
                }
                FAILED => staging.in_flight = None,
                _ => continue,
            }
            staging.state.store(WAITING, Ordering::Release);
        }
        out
    }

    /// Copies `bytes` of `source` into a free staging buffer and starts mapping it; `false`
    /// (nothing copied) when every buffer is still in flight.
    pub(crate) fn start(
        &mut self,
        device: &RenderDevice,
        queue: &RenderQueue,
        label: &'static str,
        bytes: u64,
        of: T,
        encode: impl FnOnce(&mut bevy::render::render_resource::CommandEncoder, &Buffer),
    ) -> bool {
        let Some(staging) = self.staging.iter_mut().find(|s| s.in_flight.is_none()) else {
            return false;
        };
        let mut encoder =
            device.create_command_encoder(&CommandEncoderDescriptor { label: Some(label) });
        encode(&mut encoder, &staging.buffer);
        queue.submit([encoder.finish()]);
        let state = staging.state.clone();
        staging
            .buffer
            .slice(..bytes)
            .map_async(MapMode::Read, move |result| {
                state.store(
                    if result.is_ok() { MAPPED } else { FAILED },
                    Ordering::Release,
                );
            });
        staging.in_flight = Some((bytes, of));
        true
    }
}
