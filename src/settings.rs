//! The camera component that turns traced GI on, and its settings.

use bevy::{
    core_pipeline::prepass::{DeferredPrepass, DepthPrepass, MotionVectorPrepass, NormalPrepass},
    prelude::*,
};

/// Traced diffuse global illumination for a 3D camera.
///
/// Requires the depth, normal, deferred and motion-vector prepasses (added automatically) and
/// `Msaa::Off` on the camera (insert it yourself: a warning says so otherwise). Remove the
/// component, or set `enabled: false`, and nothing of the plugin runs for this camera.
#[derive(Component, Reflect, Clone, Debug, PartialEq)]
#[reflect(Component, Default, Clone)]
#[require(DepthPrepass, NormalPrepass, DeferredPrepass, MotionVectorPrepass)]
pub struct TracedGi {
    /// Whether GI runs for this camera.
    pub enabled: bool,
    /// Far-field rays per traced pixel, 1 to 64.
    pub rays_per_pixel: u32,
    /// Resolution the far field is traced at.
    pub trace_resolution: TraceResolution,
    /// Also sample the scene's emissive surfaces at each traced pixel (one point per far ray,
    /// by area × luminance, with a shadow ray), combined with the far rays by multiple
    /// importance sampling: small emitters stop being found only by chance. Without emissive
    /// surfaces it costs nothing (the pass is specialised without it).
    pub sample_emitters: bool,
    /// How many diffuse bounces the far field carries: one (light reflected once on its way to
    /// the pixel's surface), or all of them through a world-space irradiance cache
    /// ([`WorldCacheSettings`]), the default.
    pub bounces: Bounces,
    /// The knobs of the world-space irradiance cache that [`Bounces::Multi`] reads.
    pub world_cache: WorldCacheSettings,
    /// How the noisy far irradiance is filtered.
    pub filter: FarFilter,
    /// The knobs of [`FarFilter::Spatiotemporal`].
    pub spatiotemporal: SpatiotemporalSettings,
    /// The near field: occlusion within a small radius, from the depth buffer (HBAO, the
    /// default) or traced against the scene.
    pub near_field: NearFieldSettings,
    /// Scales the indirect light added to the image (1 is physically based).
    pub intensity: f32,
    /// What the camera shows: the final image or one stage of the pipeline.
    pub debug_view: DebugView,
    /// Specialise the trace passes on the scene's features and skip passes that add nothing
    /// (see [`crate::render::specialization`]). Off: the general pipelines run everything, for comparison.
    pub specialize: bool,
}

impl Default for TracedGi {
    fn default() -> Self {
        Self {
            enabled: true,
            rays_per_pixel: 4,
            trace_resolution: TraceResolution::Half,
            sample_emitters: true,
            bounces: Bounces::Multi,
            world_cache: WorldCacheSettings::default(),
            filter: FarFilter::Spatiotemporal,
            spatiotemporal: SpatiotemporalSettings::default(),
            near_field: NearFieldSettings::default(),
            intensity: 1.0,
            debug_view: DebugView::Final,
            specialize: true,
        }
    }
}

impl TracedGi {
    /// The most rays per pixel a frame may trace.
    pub const MAX_RAYS_PER_PIXEL: u32 = 64;

    /// `rays_per_pixel` clamped to 1..=64.
    pub fn clamped_rays_per_pixel(&self) -> u32 {
        self.rays_per_pixel.clamp(1, Self::MAX_RAYS_PER_PIXEL)
    }
}

/// Insert on a [`TracedGi`] camera for one frame to start its temporal history over (a camera
/// cut, a teleport, a scene swapped under it): the plugin removes it when it extracts it, as
/// Bevy's TAA clears its `reset`. Without it the history still starts over
/// wherever reprojection finds another surface, which after a cut is almost everywhere.
#[derive(Component, Reflect, Clone, Copy, Debug, Default)]
#[reflect(Component, Default, Clone)]
pub struct ResetGiHistory;

/// Resolution of the far-field trace relative to the view.
#[derive(Reflect, Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum TraceResolution {
    /// One traced pixel per view pixel.
    Full,
    /// One traced pixel per 2×2 view pixels.
    #[default]
    Half,
    /// One traced pixel per 4×4 view pixels.
    Quarter,
}

impl TraceResolution {
    /// View pixels per traced pixel along each axis.
    pub fn scale(self) -> u32 {
        match self {
            Self::Full => 1,
            Self::Half => 2,
            Self::Quarter => 4,
        }
    }
}

/// How many diffuse bounces the far field carries.
#[derive(Reflect, Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Bounces {
    /// One bounce, the paper's method: a far ray's hit reflects Bevy's lights (with a shadow ray
    /// each) and emits; light reflected more than once is missing (indoors, most of it: a closed
    /// room of albedo 0.5 gets 1.5 of its true 2 × the emitted light).
    One,
    /// Every bounce: a far ray's hit also reflects the irradiance a world-space cache holds for
    /// its surface (sky, emitters and light bounced any number of times), which the cache
    /// gathers a ray per cell and frame ([`WorldCacheSettings`]).
    #[default]
    Multi,
}

/// The world-space irradiance cache of [`Bounces::Multi`] (`src/gi/world_cache`).
///
/// A hash grid of cells keyed by position (cells of `cell_size`, doubling in size every time the
/// distance from the camera grows by `lod_distance`... 1, 3, 7 × it) and the surface's dominant
/// normal axis. Far-ray hits look their cell up (creating it) and reflect its irradiance; each
/// frame up to `updates_per_frame` live cells trace `rays_per_update` cosine rays from the point that created them, whose hits read the cache in
/// turn, so each frame adds a bounce; a cell averages its last `max_history` samples (fewer when
/// its light changes), and one not looked up for `lifetime` frames expires (a new cell may take
/// its slot). The passes' work follows the live cells and the budget, not `slots`. Memory:
/// [`Self::BYTES_PER_SLOT`] × `slots` per camera.
#[derive(Reflect, Clone, Copy, Debug, PartialEq)]
pub struct WorldCacheSettings {
    /// Cells the cache can hold, a power of two from 256 to 2^22 (rounded up to one): 262,144 by
    /// default (16 MiB), room for about 4,000 m² of surface at the finest cell size (past 3/4
    /// full, lookups run out of probes). Slots cost memory, not time: no pass visits them all.
    pub slots: u32,
    /// Edge of the finest cells, in world units (metres): 0.15.
    pub cell_size: f32,
    /// Cells double in size at this distance from the camera, and again at 3×, 7×… (15).
    pub lod_distance: f32,
    /// Most cells updated per frame (4,096): more follows changing light faster, at a ray each
    /// (and its shadow rays). A view with more live cells updates each of them every
    /// cells / budget frames.
    pub updates_per_frame: u32,
    /// Most cells updated per frame while the cache settles (16,384): from its start, or a
    /// change of the scene's lights or sky, until its cells' history is back at `max_history`,
    /// every live cell up to this many is updated each frame, so that the cache's 78 samples of
    /// settling (16 replacing the old light, 62 ramping its history back) are as many frames
    /// however many cells live, at up to this many rays a frame for that time. A light that
    /// changes every frame (a lamp carried by a character, a turning sun) keeps the cache
    /// settling: every live cell up to this many is then updated every frame. Moved geometry
    /// alone does not raise the budget. At or below
    /// `updates_per_frame` it changes nothing (the cache then settles at the steady budget).
    pub settling_updates_per_frame: u32,
    /// Cosine rays each updated cell traces (1 to 16, default 1).
    pub rays_per_update: u32,
    /// Most samples a cell's average holds (32): longer is smoother and slower to follow light.
    pub max_history: u32,
    /// Frames a cell lives without being looked up (128). A cell that no lookup reaches within
    /// its lifetime expires: it is no longer updated and its slot may go to another cell (if its
    /// own key comes back first, it goes on with its average). Short lifetimes lose the light of
    /// cells that few rays find (a sliver of a cell on a curved wall): in a furnace of albedo
    /// 0.8, 32 frames left the sum of all bounces 2.8% low, 128 frames 1.0% (measured when
    /// expired cells were emptied, which they now are only when taken over).
    pub lifetime: u32,
}

impl Default for WorldCacheSettings {
    fn default() -> Self {
        Self {
            slots: 1 << 18,
            cell_size: 0.15,
            lod_distance: 15.0,
            updates_per_frame: 4_096,
            settling_updates_per_frame: 16_384,
            rays_per_update: 1,
            max_history: 32,
            lifetime: 128,
        }
    }
}

impl WorldCacheSettings {
    /// GPU bytes of one slot: its key, the frames it was last looked up and last listed,
    /// origin, normal, history, irradiance and sample, and an entry of each of the two lists of live cells.
    pub const BYTES_PER_SLOT: u64 = 64;
    /// Bytes of the cache's header (the lengths of the two lists of live cells).
    pub const HEADER_BYTES: u64 = 16;
    /// The most slots a cache may have (256 MiB): WebGPU's default storage binding is 128 MiB,
    /// so past 2^21 it needs an adapter that allows more.
    pub const MAX_SLOTS: u32 = 1 << 22;
    /// The most rays an updated cell traces in a frame.
    pub const MAX_RAYS_PER_UPDATE: u32 = 16;

    /// `slots` as the cache allocates it: a power of two in 256..=[`Self::MAX_SLOTS`].
    pub fn clamped_slots(&self) -> u32 {
        self.slots.clamp(256, Self::MAX_SLOTS).next_power_of_two()
    }

    /// GPU bytes of a cache with these settings.
    pub fn bytes(&self) -> u64 {
        Self::HEADER_BYTES + Self::BYTES_PER_SLOT * self.clamped_slots() as u64
    }
}

/// Filters for the far irradiance.
#[derive(Reflect, Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum FarFilter {
    /// Unfiltered: every pixel keeps its own few rays' noise.
    None,
    /// The paper's filter: a mip chain down to 1/16 of the view, then an edge-aware upsample.
    MipBlur,
    /// Temporal accumulation with reprojection, a variance-guided à-trous filter and a joint
    /// bilateral upsample (after SVGF, Schied et al. 2017), at trace resolution except the
    /// upsample: [`SpatiotemporalSettings`]. The default.
    #[default]
    Spatiotemporal,
}

/// The knobs of [`FarFilter::Spatiotemporal`].
///
/// Each traced pixel's history is reprojected into the current frame through the previous
/// view (the camera's motion: exact for static surfaces) or, where Bevy's motion vector says the
/// surface moved itself, through the motion vector (validated by distance from the camera and
/// normal, as last frame's point of a moving surface is not known in world space), blended with the new sample by α = 1/length down to 1/`max_history` (a history
/// outside 3 standard deviations of the samples around it is pulled in and shortened: light that
/// changed, an object that left; so is one more than 2× off both the pixel's fast mean and its
/// neighbours' mean, where the samples are too noisy for the first test: a light switched on
/// over a dark history; and each 8×8 block of traced pixels whose recent samples, averaged over
/// the block, are more than 10% and 4 of their standard errors off its histories shortens them
/// all: a light moved, dimmed or switched, where each pixel's own samples are too noisy to
/// tell), then
/// filtered by `atrous_levels` levels of a 5×5 à-trous kernel whose edge-stopping weights follow
/// depth (distance from the pixel's plane), normal and luminance (scaled by the pixel's
/// estimated standard deviation), and upsampled to full resolution against the G-buffer. Pixels
/// whose light no traced pixel knows (beside an emitter's edge, or on a surface narrower than the
/// trace's spacing) are traced on their own at full resolution, with 4× the rays and no history.
#[derive(Reflect, Clone, Copy, Debug, PartialEq)]
pub struct SpatiotemporalSettings {
    /// Most frames a pixel's history averages: longer is smoother and slower to follow light
    /// that changes (where the history leaves the recent samples' range, or its block's
    /// histories leave their recent samples' mean, it is shortened).
    pub max_history: u32,
    /// À-trous levels, 5×5 taps at steps 1, 2, 4, 8, 16 (0 to 5): 0 leaves the temporal
    /// accumulation unfiltered.
    pub atrous_levels: u32,
    /// Caps each new sample's luminance at the brightest of its 8 traced neighbours or, once its
    /// history has 4 frames, at the history's mean + 4 standard deviations or 10× its
    /// irradiance if higher. Stops fireflies from entering the history, at the price of
    /// darkening light that only rare paths find.
    pub firefly_clamp: bool,
    /// Luminance edge-stopping of the à-trous filter: neighbours this many standard deviations
    /// away in luminance get 1/e of the weight (SVGF's σ_l).
    pub luminance_sigma: f32,
}

impl Default for SpatiotemporalSettings {
    fn default() -> Self {
        Self {
            max_history: 32,
            atrous_levels: 4,
            firefly_clamp: true,
            luminance_sigma: 4.0,
        }
    }
}

impl SpatiotemporalSettings {
    /// The most à-trous levels (steps 1 to 16).
    pub const MAX_ATROUS_LEVELS: u32 = 5;
}

/// The near field: how much of each pixel's hemisphere is blocked within `radius`, the
/// ambient-occlusion term of the composite (indirect = albedo × AO detail × far irradiance).
///
/// The paper takes what is blocked within the radius as black and the far field as the rest.
/// Here the far trace shades its hits within the radius as any other (a sunlit wall beside a
/// floor lights it; an emitter there shines), so the traced irradiance holds all the occlusion
/// the trace resolves, and the composite multiplies it by each pixel's AO over the mean AO of
/// the full-resolution pixels of its traced block on its surface: the near field supplies only
/// the detail that the trace's resolution does not resolve (contact shadows, per pixel), and
/// an error of its own that spans more than a block cancels. (At [`TraceResolution::Full`] it
/// changes nothing; where a block's mean AO is under 0.1 the quotient stops there.) The paper
/// computes this term from a distance field; here it comes from the depth buffer
/// ([`NearFieldOcclusion::Hbao`]) or from rays against the scene's BVH
/// ([`NearFieldOcclusion::RayTraced`], its exact counterpart, which sees what the screen does
/// not).
#[derive(Reflect, Clone, Copy, Debug, PartialEq)]
pub struct NearFieldSettings {
    /// How the occlusion is found.
    pub occlusion: NearFieldOcclusion,
    /// World-space radius of the near field.
    pub radius: f32,
    /// 0 turns the near field off (the far trace's irradiance is composed as traced); 1 is the
    /// full effect.
    pub strength: f32,
}

impl Default for NearFieldSettings {
    fn default() -> Self {
        Self {
            occlusion: NearFieldOcclusion::default(),
            radius: 0.5,
            strength: 1.0,
        }
    }
}

/// How the near field's occlusion is found. Both give the cosine-weighted share of the
/// hemisphere not blocked within the radius; they differ in what they see and what they cost.
/// Either's estimate is averaged over 16 frames into a per-pixel history, reprojected
/// through Bevy's motion vectors and kept where the pixel's depth is within 5% of the
/// history's (so a camera moving towards a surface faster than that a frame keeps none there;
/// restarted
/// by [`ResetGiHistory`] and by a change of these settings). A simplification: an occluder that
/// comes or goes without changing a pixel's depth (an object moving over the floor, its
/// contact shadow) reaches that pixel's AO over the history's length (1/16 of the change a
/// frame once the history is full), as with temporally accumulated AO elsewhere.
#[derive(Reflect, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum NearFieldOcclusion {
    /// Horizon-based ambient occlusion from the depth buffer: per pixel, `directions`
    /// screen-space directions (in opposite pairs: slices through the view vector) of `steps`
    /// depth samples each find each slice's horizons within the radius, and the visible arc
    /// between them is integrated cosine-weighted, exactly (after Bavoil & Sainz 2008 and
    /// Jimenez et al. 2016). Blind to what the depth buffer hides (behind objects, off screen)
    /// and takes what it sees as solid behind (a thin beam hides all below it).
    Hbao {
        /// Screen-space directions searched per pixel and frame (1 to 32).
        directions: u32,
        /// Samples along each direction (1 to 32).
        steps: u32,
    },
    /// Cosine-weighted rays of the radius's length traced against the scene's BVH from every
    /// pixel, at full resolution: the occlusion the method's near field stands for, without the
    /// screen's blind spots, unfiltered (its noise shows at few rays).
    RayTraced {
        /// Rays per pixel and frame (1 to 64).
        rays_per_pixel: u32,
    },
}

impl NearFieldOcclusion {
    /// The most rays per pixel [`NearFieldOcclusion::RayTraced`] traces in a frame.
    pub const MAX_RAYS_PER_PIXEL: u32 = 64;
}

impl Default for NearFieldOcclusion {
    /// HBAO with 4 directions (two perpendicular slices) of 6 steps a frame: the slices turn
    /// every frame and the near field's history averages 16 frames of them. One slice a frame
    /// is as accurate over the Cornell box's and the atrium's pixels (docs/results/near_field.md) at
    /// half the cost, but the turning slice is what the final image flickers with where the
    /// near field sees occluders: in the atrium (before its arches were fixed) the default's
    /// flicker was 0.0012 with one slice and 0.0006 with two (0.0002 without a near field;
    /// docs/results/near_field.md). Beside a wall two slices read +1.6 to +2.6% of the closed form,
    /// one slice up to +10% (it averages each slice's visibility rather than dividing the
    /// slices' sums).
    fn default() -> Self {
        Self::Hbao {
            directions: 4,
            steps: 6,
        }
    }
}

/// What a GI camera shows: the final image, or a stage of the paper's figure 2.
#[derive(Reflect, Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum DebugView {
    /// Bevy's direct light plus traced indirect light.
    #[default]
    Final,
    /// Bevy's direct light only (its ambient light is off under GI).
    DirectOnly,
    /// Raw far irradiance, unfiltered, divided by π (the radiance a white surface would reflect).
    RawFarIrradiance,
    /// Filtered far irradiance, divided by π.
    FilteredFarIrradiance,
    /// The AO term.
    AmbientOcclusion,
    /// The indirect term alone: albedo × AO × filtered far irradiance / π.
    IndirectOnly,
    /// The indirect irradiance before albedo: AO × filtered far irradiance / π (what the accuracy
    /// benchmark compares with the reference).
    IndirectIrradiance,
    /// With a [`TracedGiReference`](crate::reference::TracedGiReference): the standard error of
    /// the reference irradiance's luminance, divided by π (black without one).
    StandardError,
    /// With [`FarFilter::Spatiotemporal`]: frames of history at each pixel over `max_history`,
    /// grey (black without that filter).
    HistoryLength,
    /// With [`FarFilter::Spatiotemporal`]: the filter's estimate of the standard deviation of
    /// the far irradiance's luminance after filtering, divided by π (black without that filter).
    FarStandardDeviation,
    /// With [`Bounces::Multi`]: the world cache's irradiance at each pixel's surface, divided by
    /// π (the cells show as blocks; black where no far ray has looked a cell up yet, and
    /// without the cache).
    WorldCache,
}

impl DebugView {
    /// All views, in the order a viewer cycles through them.
    pub const ALL: [DebugView; 11] = [
        Self::Final,
        Self::DirectOnly,
        Self::RawFarIrradiance,
        Self::FilteredFarIrradiance,
        Self::AmbientOcclusion,
        Self::IndirectOnly,
        Self::IndirectIrradiance,
        Self::StandardError,
        Self::HistoryLength,
        Self::FarStandardDeviation,
        Self::WorldCache,
    ];

    /// The value `shaders/render/bindings.wgsl` knows this view by.
    pub fn shader_index(self) -> u32 {
        Self::ALL.iter().position(|v| *v == self).unwrap() as u32
    }

    /// Whether the view replaces Bevy's image rather than adding to it.
    pub fn replaces_image(self) -> bool {
        matches!(
            self,
            Self::RawFarIrradiance
                | Self::FilteredFarIrradiance
                | Self::AmbientOcclusion
                | Self::IndirectOnly
                | Self::IndirectIrradiance
                | Self::StandardError
                | Self::HistoryLength
                | Self::FarStandardDeviation
                | Self::WorldCache
        )
    }

    /// The next view, wrapping around.
    pub fn next(self) -> Self {
        Self::ALL[(self.shader_index() as usize + 1) % Self::ALL.len()]
    }
}
