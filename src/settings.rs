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
/// changed, an object that left), then
/// filtered by `atrous_levels` levels of a 5×5 à-trous kernel whose edge-stopping weights follow
/// depth (distance from the pixel's plane), normal and luminance (scaled by the pixel's
/// estimated standard deviation), and upsampled to full resolution against the G-buffer.
#[derive(Reflect, Clone, Copy, Debug, PartialEq)]
pub struct SpatiotemporalSettings {
    /// Most frames a pixel's history averages: longer is smoother and slower to follow light
    /// that changes (where the history leaves the recent samples' range it is shortened).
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
/// ambient-occlusion term of the composite (indirect = albedo × AO × far irradiance).
///
/// Far rays blocked closer than `radius` are left out of the far average, so the two meet
/// without counting a direction twice (emitters within the radius still shine: their light is
/// kept). The paper computes this term from a distance field; here it comes from the depth
/// buffer ([`NearFieldOcclusion::Hbao`]) or from rays against the scene's BVH
/// ([`NearFieldOcclusion::RayTraced`], its exact counterpart, which sees what the screen does not).
#[derive(Reflect, Clone, Copy, Debug, PartialEq)]
pub struct NearFieldSettings {
    /// How the occlusion is found.
    pub occlusion: NearFieldOcclusion,
    /// World-space radius of the near field.
    pub radius: f32,
    /// 0 turns the near field off (and every far ray then counts, however close its hit); 1 is
    /// the full effect.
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
#[derive(Reflect, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum NearFieldOcclusion {
    /// Horizon-based ambient occlusion from the depth buffer: per pixel, `directions`
    /// screen-space directions (in opposite pairs: slices through the view vector) of `steps`
    /// depth samples each find each slice's horizons within the radius, and the visible arc
    /// between them is integrated cosine-weighted, exactly (after Bavoil & Sainz 2008 and
    /// Jimenez et al. 2016). Blind to what the depth buffer hides (behind objects, off screen)
    /// and takes what it sees as solid behind (a thin beam hides all below it).
    Hbao {
        /// Screen-space directions searched per pixel (1 to 32).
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
    /// HBAO with 4 directions (2 slices) of 6 steps: as accurate as 6 directions beside a wall
    /// (`tests/near_field.rs`) at two thirds of the cost (README: the near field).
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
}

impl DebugView {
    /// All views, in the order a viewer cycles through them.
    pub const ALL: [DebugView; 10] = [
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
        )
    }

    /// The next view, wrapping around.
    pub fn next(self) -> Self {
        Self::ALL[(self.shader_index() as usize + 1) % Self::ALL.len()]
    }
}
