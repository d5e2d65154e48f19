//! The command line as clap sees it: flags as close to what the user types as possible. Defaults
//! come from the library's parameter structs, so there is one place for each. `config` turns
//! these into the library's parameters.

use std::fmt;
use std::path::PathBuf;
use std::str::FromStr;

use clap::builder::{PossibleValuesParser, TypedValueParser};
use clap::{Args, Parser, Subcommand};
use nebula::io::exr::Precision;
use nebula::skybox::{Engine, Layout};
use nebula::{
    BakeMethod, Camera, Caster, GasParams, Model, Palette, Preset, RenderParams, Star, ToneMap, Vec3,
    params::{Framing, Sky, Spikes},
};

#[derive(Debug, Parser)]
#[command(
    name = "nebula",
    version,
    about = "Render procedural emission nebulae (after Carlson 2011)",
    long_about = "Render procedural emission nebulae (after Carlson 2011).\n\n\
        Gas from octaves of improved Perlin noise, an emission volume baked from the optical \
        depth toward an ionizing star, and front-to-back ray casting. With no subcommand, \
        `nebula` renders the default nebula to nebula.png.",
    after_help = "Run `nebula render --help` or `nebula export --help` for their options."
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Generate, bake and render a nebula to a PNG (or render an exported volume).
    Render(RenderArgs),
    /// Write a density or emission volume as NRRD or OpenVDB.
    #[command(subcommand)]
    Export(ExportCommand),
    /// Open a window and explore the nebula live: orbit, zoom, fly through, move the star.
    View(ViewerArgs),
    /// Render the sky seen from a point as a cube map or panorama for a game engine.
    Skybox(SkyboxArgs),
    /// Render an animation's frames (keys in a scene file, or an orbit), as images or a video.
    Animate(AnimateArgs),
}

#[derive(Debug, Args)]
pub struct AnimateArgs {
    #[command(flatten)]
    pub gas: GasArgs,
    #[command(flatten)]
    pub bake: BakeArgs,
    #[command(flatten)]
    pub view: ViewArgs,
    /// Take everything, the `[animation]` keys included, from this scene file; flags given beside
    /// it override its values. Its camera is where the animation starts, without framing.
    #[arg(long, value_name = "FILE.toml", help_heading = "Input", conflicts_with_all = ["preset"])]
    pub scene: Option<PathBuf>,
    /// Write the run's effective scene to this TOML file: every parameter, the stars as placed,
    /// the starting camera as framed and the `[animation]` with the flags' orbit, duration and
    /// fps, so that `animate --scene` renders the same frames again.
    #[arg(long, value_name = "FILE.toml", help_heading = "Input")]
    pub save_scene: Option<PathBuf>,
    /// Turns of the eye about the target over the animation, at the eye's distance and height,
    /// counterclockwise seen from above; negative turns the other way [default: the scene's, or 0].
    #[arg(long, allow_hyphen_values = true, value_name = "TURNS", value_parser = parse_finite, help_heading = "Animation")]
    pub orbit: Option<f32>,
    /// Length of the animation in seconds [default: the scene's, or 10].
    #[arg(long, allow_hyphen_values = true, value_name = "SECONDS", value_parser = parse_finite, help_heading = "Animation")]
    pub duration: Option<f32>,
    /// Frames per second [default: the scene's, or 30].
    #[arg(long, allow_hyphen_values = true, value_name = "F", value_parser = parse_finite, help_heading = "Animation")]
    pub fps: Option<f32>,
    /// Render only frames A to B - 1 (A..B) or A to B (A..=B), counted from 0: one shard of a
    /// long job; every frame is the same whoever renders it [default: all].
    #[arg(long, value_name = "A..B|A..=B", value_parser = parse_frame_range, help_heading = "Animation")]
    pub frames: Option<FrameRange>,
    /// The frames to write, with %04d (or %d, %06d, ...) for the frame number: PNG (tone mapped)
    /// or EXR (linear light and opacity). Its folder is made if missing.
    #[arg(short, long, value_name = "DIR/frame-%04d.png", help_heading = "Animation")]
    pub output: Option<PathBuf>,
    /// Also encode the frames into this video with ffmpeg (which must be on PATH): .mp4, .mov,
    /// .mkv or .webm.
    #[arg(long, value_name = "FILE.mp4", help_heading = "Animation")]
    pub video: Option<PathBuf>,
    /// ffmpeg's output options in place of `-c:v libx264 -pix_fmt yuv420p`, split at spaces.
    #[arg(
        long,
        allow_hyphen_values = true,
        value_name = "ARGS",
        requires = "video",
        help_heading = "Animation"
    )]
    pub ffmpeg_args: Option<String>,
    #[command(flatten)]
    pub encoding: EncodingArgs,
    /// Generate, bake and render on the GPU.
    #[arg(long)]
    pub gpu: bool,
    #[command(flatten)]
    pub memory: MemoryArgs,
    /// Draw no stars: neither the background field nor the ionizing stars.
    #[arg(long, help_heading = "Camera and image")]
    pub no_stars: bool,
    #[command(flatten)]
    pub report: ReportArgs,
}

/// How the pictures' volumes are held: `render`, `skybox` and `animate`.
#[derive(Debug, Args)]
pub struct MemoryArgs {
    /// Make the gas slice by slice and keep neither it nor the emission whole: about 8 bytes a
    /// voxel instead of 40, for the noise evaluated four times. The default where the volumes
    /// held whole would pass 1 GiB (above about 310^3). The gas and its light are the same, bit
    /// for bit (drawn ionizing stars are dimmed through the caster's 16-bit copy). Only for what
    /// reads the gas slice by slice: no --warp, no --star auto, --fronts 0, a camera not framed,
    /// the thesis model by the sweep, on the CPU (as under --preset thesis), and for animations
    /// stars that keys do not move.
    #[arg(long)]
    pub low_memory: bool,
}

/// Frames `start` to `end - 1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameRange {
    pub start: u32,
    pub end: u64,
}

fn parse_frame_range(s: &str) -> Result<FrameRange, String> {
    const EXPECTED: &str = "expected a range of frames A..B (B not included) or A..=B, whole numbers";
    let (a, b, inclusive) = match s.split_once("..=") {
        Some((a, b)) => (a, b, true),
        None => match s.split_once("..") {
            Some((a, b)) => (a, b, false),
            None => return Err(EXPECTED.to_string()),
        },
    };
    let start: u32 = a.trim().parse().map_err(|_| EXPECTED.to_string())?;
    let end: u32 = b.trim().parse().map_err(|_| EXPECTED.to_string())?;
    Ok(FrameRange { start, end: u64::from(end) + u64::from(inclusive) })
}

#[derive(Debug, Args)]
pub struct SkyboxArgs {
    #[command(flatten)]
    pub gas: GasArgs,
    #[command(flatten)]
    pub bake: BakeArgs,
    #[command(flatten)]
    pub look: LookArgs,
    /// Where the sky is seen from, inside the cube or outside it [default: 1.3,0.75,2.2, or the
    /// scene's eye].
    #[arg(long, allow_hyphen_values = true, value_name = "X,Y,Z", default_value_t = Numbers(Camera::default().eye.to_array()), help_heading = "Skybox")]
    pub eye: Numbers<3>,
    /// Pixels per side of each face, 1 to 8192; an equirect panorama is 2N x N.
    #[arg(long, allow_hyphen_values = true, value_name = "N", default_value_t = 1024, value_parser = parse_integer::<u32>, help_heading = "Skybox")]
    pub face_size: u32,
    /// Whose conventions the faces follow: opengl (GL and Vulkan cube maps in nebula's axes),
    /// unity (6-sided skybox material), godot (Cubemap import) or unreal (lat-long TextureCube import).
    #[arg(long, default_value = Engine::OpenGl.name(), value_parser = named(&Engine::ALL, Engine::name), help_heading = "Skybox")]
    pub engine: Engine,
    /// How the faces are put into files: faces (six files PATH_NAME.ext), cross (4x3), strip
    /// (6x1 in the engine's order), grid (Godot's 2x3) or equirect (a 2N x N panorama)
    /// [default: the engine's: faces; grid for godot; equirect for unreal].
    #[arg(long, value_parser = named(&Layout::ALL, Layout::name), help_heading = "Skybox")]
    pub layout: Option<Layout>,
    /// Where to write: PATH.png (tone mapped) or PATH.exr (linear light and opacity); with
    /// --layout faces, the six files PATH_NAME.png.
    #[arg(short, long, value_name = "PATH.png|PATH.exr", default_value = "skybox.png")]
    pub output: PathBuf,
    #[command(flatten)]
    pub encoding: EncodingArgs,
    /// Take gas, stars, bands, caster and tone (and the eye) from this scene file; flags given
    /// beside it override its values.
    #[arg(long, value_name = "FILE.toml", help_heading = "Input", conflicts_with_all = ["preset"])]
    pub scene: Option<PathBuf>,
    /// Write the run's effective scene to this TOML file (the stars as placed, the eye, the face
    /// size as the image size).
    #[arg(long, value_name = "FILE.toml", help_heading = "Input")]
    pub save_scene: Option<PathBuf>,
    /// Generate, bake and render on the GPU.
    #[arg(long)]
    pub gpu: bool,
    #[command(flatten)]
    pub memory: MemoryArgs,
    /// Draw no stars: neither the background field nor the ionizing stars.
    #[arg(long, help_heading = "Camera and image")]
    pub no_stars: bool,
    #[command(flatten)]
    pub report: ReportArgs,
}

#[derive(Debug, Args)]
pub struct ViewerArgs {
    #[command(flatten)]
    pub gas: GasArgs,
    #[command(flatten)]
    pub bake: BakeArgs,
    #[command(flatten)]
    pub view: ViewArgs,
    /// Start from this scene file (TOML, as the viewer's Save writes); flags given beside it
    /// override its values.
    #[arg(long, value_name = "FILE.toml", help_heading = "Input", conflicts_with_all = ["preset"])]
    pub scene: Option<PathBuf>,
    /// Write the scene shown when the viewer starts (stars placed, camera framed) to this TOML file.
    #[arg(long, value_name = "FILE.toml", help_heading = "Input")]
    pub save_scene: Option<PathBuf>,
    /// Ray cast on the CPU even where there is a GPU.
    #[arg(long, conflicts_with = "gpu")]
    pub cpu: bool,
    /// Draw on the GPU path whatever the adapter, a software rasteriser (lavapipe, llvmpipe,
    /// SwiftShader, WARP) included; without it such an adapter is passed over for the CPU caster.
    #[arg(long)]
    pub gpu: bool,
    /// Draw no stars: neither the background field nor the ionizing stars.
    #[arg(long, help_heading = "Camera and image")]
    pub no_stars: bool,
    /// Render this many frames once the scene is ready, print their times, and exit.
    #[arg(long, allow_hyphen_values = true, value_name = "N", value_parser = parse_repeat, help_heading = "Reporting")]
    pub frames: Option<u32>,
    /// With --frames: save the window's image to this PNG before exiting.
    #[arg(long, value_name = "FILE.png", requires = "frames", help_heading = "Reporting")]
    pub screenshot: Option<PathBuf>,
    /// With --frames: orbit the camera this many degrees after each frame, so that every timed
    /// frame is a new view at full size (the fps while orbiting).
    #[arg(long, allow_hyphen_values = true, value_name = "DEG", requires = "frames", value_parser = parse_finite, help_heading = "Reporting")]
    pub orbit: Option<f32>,
    /// With --orbit: cast the frames as while a user turns the view, at the reduced resolution
    /// that holds 40 ms a frame, then stop and report how long after the last move the
    /// full-size frame was shown.
    #[arg(long, requires = "orbit", help_heading = "Reporting")]
    pub moving: bool,
}

#[derive(Debug, Subcommand)]
pub enum ExportCommand {
    /// Write the gas densities (channels H, O, S, neutral).
    Density(ExportDensityArgs),
    /// Write the baked emission (channels r, g, b, alpha).
    Emission(ExportEmissionArgs),
    /// Write hydrogen's ionized fraction x by the physical model (one float channel, NRRD).
    Ionization(ExportIonizationArgs),
}

#[derive(Debug, Args)]
pub struct RenderArgs {
    #[command(flatten)]
    pub gas: GasArgs,
    #[command(flatten)]
    pub bake: BakeArgs,
    #[command(flatten)]
    pub view: ViewArgs,
    /// Render this exported emission volume instead of generating one.
    #[arg(long, value_name = "FILE.nrrd", help_heading = "Input",
          conflicts_with_all = ["density", "size", "seed", "frequency", "fade_radius", "density_scale",
                               "gain", "contrast", "coupling", "ridges", "star", "palette", "colors",
                               "oxygen_ramp", "hydrogen_ramp", "sulfur_ramp", "sharpness", "sculpt", "globules", "bake", "fronts",
                               "model", "cube_size_pc", "hydrogen_density", "ionizing_photons", "temperature", "age"])]
    pub emission: Option<PathBuf>,
    /// Bake and render this exported density volume instead of generating one.
    #[arg(long, value_name = "FILE.nrrd", help_heading = "Input",
          conflicts_with_all = ["size", "seed", "frequency", "fade_radius", "density_scale", "gain", "contrast",
                               "coupling", "ridges"])]
    pub density: Option<PathBuf>,
    /// Render this scene file (TOML: gas, stars, bands, camera, image size, tone); flags given
    /// beside it override its values. Its camera is used as it is, without framing.
    #[arg(long, value_name = "FILE.toml", help_heading = "Input", conflicts_with_all = ["density", "emission", "preset"])]
    pub scene: Option<PathBuf>,
    /// Write the run's effective scene to this TOML file: every parameter, with the stars as
    /// placed and the camera as framed, so `--scene` renders the same image again.
    #[arg(long, value_name = "FILE.toml", help_heading = "Input", conflicts_with_all = ["density", "emission"])]
    pub save_scene: Option<PathBuf>,
    /// The image to write: a PNG (tone mapped), or an OpenEXR file (.exr: linear light and
    /// opacity as cast, no tone map).
    #[arg(short, long, value_name = "FILE.png|FILE.exr", default_value = "nebula.png")]
    pub output: PathBuf,
    #[command(flatten)]
    pub encoding: EncodingArgs,
    /// Generate, bake and render on the GPU (Vulkan, Metal, DX12 or GL through wgpu).
    #[arg(long)]
    pub gpu: bool,
    #[command(flatten)]
    pub memory: MemoryArgs,
    /// Render the frame this many times and report the median frame time with --timings.
    #[arg(long, allow_hyphen_values = true, value_name = "N", default_value_t = 1, value_parser = parse_repeat, help_heading = "Reporting")]
    pub repeat: u32,
    /// Draw no stars: neither the background field nor the ionizing star (the thesis draws none).
    #[arg(long, help_heading = "Camera and image")]
    pub no_stars: bool,
    #[command(flatten)]
    pub report: ReportArgs,
}

#[derive(Debug, Args)]
pub struct ExportDensityArgs {
    #[command(flatten)]
    pub gas: GasArgs,
    /// The preset whose gas this is: default (octave gain 0.6, contrast 6, coupling 0.8, ridges 0.1) or thesis (gain 0.5, four independent smooth fields).
    #[arg(long, default_value = Preset::default().name(), value_parser = named(&Preset::ALL, Preset::name))]
    pub preset: Preset,
    /// The file to write: NRRD (.nrrd) or OpenVDB (.vdb: float grids hydrogen, oxygen, sulfur, neutral).
    #[arg(short, long, value_name = "FILE.nrrd|FILE.vdb", default_value = "density.nrrd")]
    pub output: PathBuf,
    /// Make and write the gas slice by slice, never holding it whole (the default where it would
    /// pass 1 GiB held whole); without --warp. The file is the same, bit for bit (OpenVDB's is
    /// written in two passes, each slab of slices made twice).
    #[arg(long)]
    pub low_memory: bool,
    #[command(flatten)]
    pub report: ReportArgs,
}

/// What an export bakes from: the gas (generated, or a density file), the bake and the preset.
#[derive(Debug, Args)]
pub struct ExportSourceArgs {
    #[command(flatten)]
    pub gas: GasArgs,
    #[command(flatten)]
    pub bake: BakeArgs,
    /// The preset whose gas, bands and star these are: default (its own gas, bands of sharpness 8,
    /// the star placed from the gas) or thesis (the thesis's gas and bands, the star at the centre).
    #[arg(long, default_value = Preset::default().name(), value_parser = named(&Preset::ALL, Preset::name))]
    pub preset: Preset,
    /// Bake this exported density volume instead of generating one.
    #[arg(long, value_name = "FILE.nrrd", help_heading = "Input",
          conflicts_with_all = ["size", "seed", "frequency", "fade_radius", "density_scale", "gain", "contrast",
                               "coupling", "ridges"])]
    pub density: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct ExportEmissionArgs {
    #[command(flatten)]
    pub source: ExportSourceArgs,
    /// The file to write: NRRD (.nrrd) or OpenVDB (.vdb: a float grid density, the opacity, and a
    /// vec3s grid emission, the light).
    #[arg(short, long, value_name = "FILE.nrrd|FILE.vdb", default_value = "emission.nrrd")]
    pub output: PathBuf,
    /// Bake and write slice by slice, holding neither the gas nor the emission whole (the default
    /// where they would pass 1 GiB held whole), with the thesis pipeline's gas (no --warp, no
    /// --star auto, --model thesis, --bake sweep). The file is the same, bit for bit.
    #[arg(long)]
    pub low_memory: bool,
    #[command(flatten)]
    pub report: ReportArgs,
}

#[derive(Debug, Args)]
pub struct ExportIonizationArgs {
    #[command(flatten)]
    pub source: ExportSourceArgs,
    /// The NRRD file to write: the ionized fraction, one float per voxel, placed as the other volumes.
    #[arg(short, long, value_name = "FILE.nrrd", default_value = "ionization.nrrd")]
    pub output: PathBuf,
    #[command(flatten)]
    pub report: ReportArgs,
}

#[derive(Debug, Args)]
#[command(next_help_heading = "Gas")]
pub struct GasArgs {
    /// Voxels per side of the cube (at least 8).
    #[arg(long, allow_hyphen_values = true, value_name = "N", default_value_t = GasParams::default().size, value_parser = parse_integer::<usize>)]
    pub size: usize,
    /// Picks the nebula: every 64-bit seed gives a different one.
    #[arg(long, allow_hyphen_values = true, value_name = "SEED", default_value_t = GasParams::default().seed, value_parser = parse_integer::<u64>)]
    pub seed: u64,
    /// Noise cycles across the cube in the first octave; octaves double it until the wavelength is under two voxels.
    #[arg(long, allow_hyphen_values = true, value_name = "CYCLES", default_value_t = GasParams::default().base_frequency, value_parser = parse_finite)]
    pub frequency: f32,
    /// Distance from the centre where the gas has faded to nothing (the cube's half-side is 1; at most √3).
    #[arg(long, allow_hyphen_values = true, value_name = "R", default_value_t = GasParams::default().fade_radius, value_parser = parse_finite)]
    pub fade_radius: f32,
    /// Density multipliers for hydrogen, oxygen, sulfur and neutral gas.
    #[arg(long, allow_hyphen_values = true, value_name = "H,O,S,N", default_value_t = Numbers(GasParams::default().density_scale))]
    pub density_scale: Numbers<4>,
    /// Each octave's amplitude relative to the one before, in (0, 1]: more puts structure at small scales [default: from the preset].
    #[arg(long, allow_hyphen_values = true, value_name = "G", value_parser = parse_finite)]
    pub gain: Option<f32>,
    /// Density contrast in [0, 12]: dense clumps in thin gas, as in turbulence (0: the thesis's linear gas) [default: from the preset].
    #[arg(long, allow_hyphen_values = true, value_name = "C", value_parser = parse_finite)]
    pub contrast: Option<f32>,
    /// How much the elements and the neutral gas share one gas, in [0, 1]: 1 puts every element in
    /// the same clumps, the densest of them neutral (0: the thesis's four independent fields) [default: from the preset].
    #[arg(long, allow_hyphen_values = true, value_name = "M", value_parser = parse_finite)]
    pub coupling: Option<f32>,
    /// How ridged each octave is, in [0, 1]: 1 turns the gas into thin sheets and filaments (0: the thesis's smooth octaves) [default: from the preset].
    #[arg(long, allow_hyphen_values = true, value_name = "R", value_parser = parse_finite)]
    pub ridges: Option<f32>,
    /// Domain warping in [0, 0.5] cube units: the gas is read at positions moved by a smooth random displacement this large, which bends it into swirls and folds (0: the thesis's gas) [default: from the preset].
    #[arg(long, allow_hyphen_values = true, value_name = "W", value_parser = parse_finite)]
    pub warp: Option<f32>,
}

#[derive(Debug, Args)]
#[command(next_help_heading = "Emission")]
pub struct BakeArgs {
    /// An ionizing star; repeat for several (at most 8). `auto` places one from the gas (in a cavity
    /// near the centre, where it lights a large region), `auto:N` a small cluster of N (the same
    /// star and N - 1 fainter companions, reach 0.5, where the gas around it is most open); X,Y,Z[,L] puts one there in cube
    /// coordinates (the cube is [-1, 1]^3; a star may be outside), L scaling how far its light
    /// reaches (default 1). Each voxel glows by the star that reaches it best [default: auto; 0,0,0 under --preset thesis]
    #[arg(long, allow_hyphen_values = true, value_name = "auto[:N]|X,Y,Z[,L]", value_parser = parse_star)]
    pub star: Vec<StarArg>,
    /// Element colours: sho (sulfur red, hydrogen green, oxygen blue), hubble (the Hubble palette as processed images show it: gold and red rims, teal inside), hydrogen (hydrogen alone, red), hoo (hydrogen red, oxygen teal) or natural (true colour: the lines through the CIE 1931 observer) [default: hubble; sho under --preset thesis]
    #[arg(long, value_parser = named(&Palette::ALL, Palette::name))]
    pub palette: Option<Palette>,
    /// Custom colours of hydrogen, oxygen and sulfur as sRGB hex, e.g. ff2010,20c0ff,ff9000 (in place of --palette).
    #[arg(long, value_name = "H,O,S", value_parser = parse_colours)]
    pub colors: Option<[[f32; 3]; 3]>,
    /// Oxygen's band of optical depth: it emits where a < x < b, most in the middle [default: from the preset: -0.2,0.25, or -0.2,0.4 under thesis].
    #[arg(long, allow_hyphen_values = true, value_name = "A,B")]
    pub oxygen_ramp: Option<Numbers<2>>,
    /// Hydrogen's band of optical depth [default: from the preset: -0.1,0.45, or 0.15,0.4 under thesis].
    #[arg(long, allow_hyphen_values = true, value_name = "A,B")]
    pub hydrogen_ramp: Option<Numbers<2>>,
    /// Sulfur's band of optical depth [default: from the preset: 0.25,0.45, or 0.16,0.4 under thesis].
    #[arg(long, allow_hyphen_values = true, value_name = "A,B")]
    pub sulfur_ramp: Option<Numbers<2>>,
    /// The bands' shape in [2, 32]: strength 1 - |u|^K across a band, 2 the thesis's parabola; more is flat inside and steep at the edges, for crisp fronts [default: from the preset].
    #[arg(long, allow_hyphen_values = true, value_name = "K", value_parser = parse_finite)]
    pub sharpness: Option<f32>,
    /// How far the stars shape their gas, in [0, 1]: the depth toward them taken through the gas as generated, the gas then made thin, smooth and dust-free where it is ionized and kept where dense gas shadows it, so that fronts are sharp and pillars point at the stars; 0 leaves the gas as generated [default: from the preset: 1, or 0 under thesis].
    #[arg(long, allow_hyphen_values = true, value_name = "AMOUNT", value_parser = parse_finite)]
    pub sculpt: Option<f32>,
    /// How many dense neutral globules the stars' cavity holds, 0 to 256: dark silhouettes against the bright gas behind, each with a bright rim toward the star and a shadowed tail away from it; seeded where the sculpted gas is ionized, so only with --sculpt above 0 [default: from the preset: 224, or 0 under thesis].
    #[arg(long, value_name = "COUNT")]
    pub globules: Option<u32>,
    /// How the optical depth toward the star is computed: exact integrates every voxel's segment.
    #[arg(long, value_name = "METHOD", default_value = BakeMethod::default().name(), value_parser = named(&BakeMethod::ALL, BakeMethod::name))]
    pub bake: BakeMethod,
    #[command(flatten)]
    pub physical: PhysicalArgs,
}

/// The physical emission model's inputs (`nebula::params::PhysicalParams`).
#[derive(Debug, Args)]
#[command(next_help_heading = "Physical model (--model physical)")]
pub struct PhysicalArgs {
    /// What turns the gas into light: thesis (bands of optical depth toward the stars) or physical (photoionization: each star's ionizing photons through the gas, hydrogen's ionized fraction from ionization and recombination, the lines from the ionization state; sizes in parsecs).
    #[arg(long, value_name = "MODEL", default_value = Model::default().name(), value_parser = named(&Model::ALL, Model::name))]
    pub model: Model,
    /// The cube's side in parsecs [default: 16].
    #[arg(long, allow_hyphen_values = true, value_name = "PC", value_parser = parse_number)]
    pub cube_size_pc: Option<f64>,
    /// Hydrogen number density in cm^-3 where the hydrogen channel is 1 [default: 100].
    #[arg(long, allow_hyphen_values = true, value_name = "N0", value_parser = parse_number)]
    pub hydrogen_density: Option<f64>,
    /// Ionizing photons per second: one rate for every star, or one per star, comma-separated [default: 5.62e48, an O7 V star].
    #[arg(long, allow_hyphen_values = true, value_name = "Q[,Q...]", value_parser = parse_numbers)]
    pub ionizing_photons: Option<Rates>,
    /// Gas temperature in kelvin; it sets the recombination coefficient [default: 1e4].
    #[arg(long, allow_hyphen_values = true, value_name = "K", value_parser = parse_number)]
    pub temperature: Option<f64>,
    /// Megayears since the stars turned on in neutral gas: the ionization front on its way out. Without it, the equilibrium.
    #[arg(long, allow_hyphen_values = true, value_name = "MYR", value_parser = parse_number)]
    pub age: Option<f64>,
}

/// Photon rates as typed: one or more numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct Rates(pub Vec<f64>);

fn parse_number(s: &str) -> Result<f64, String> {
    s.trim().parse::<f64>().map_err(|_| "expected a number".to_string())
}

fn parse_numbers(s: &str) -> Result<Rates, String> {
    s.split(',')
        .map(|v| v.trim().parse::<f64>().map_err(|_| "expected numbers separated by commas".to_string()))
        .collect::<Result<Vec<_>, _>>()
        .map(Rates)
}

#[derive(Debug, Args)]
#[command(next_help_heading = "Camera and image")]
pub struct ViewArgs {
    /// Where the eye is; inside the cube works too. Giving it (or --target) turns the default
    /// preset's framing off [default: the lit nebula framed from 1.3,0.75,2.2's direction; 1.3,0.75,2.2 under --preset thesis].
    #[arg(long, allow_hyphen_values = true, value_name = "X,Y,Z")]
    pub eye: Option<Numbers<3>>,
    /// The point looked at [default: the centre of the light; 0,0,0 under --preset thesis].
    #[arg(long, allow_hyphen_values = true, value_name = "X,Y,Z")]
    pub target: Option<Numbers<3>>,
    /// Which way is up in the image.
    #[arg(long, allow_hyphen_values = true, value_name = "X,Y,Z", default_value_t = Numbers(Camera::default().up.to_array()))]
    pub up: Numbers<3>,
    /// Vertical field of view in degrees, in (0, 180).
    #[arg(long, allow_hyphen_values = true, value_name = "DEGREES", default_value_t = Camera::default().fov_y_degrees, value_parser = parse_finite)]
    pub fov: f32,
    /// Image width in pixels.
    #[arg(long, allow_hyphen_values = true, value_name = "PIXELS", default_value_t = RenderParams::default().width, value_parser = parse_integer::<u32>)]
    pub width: u32,
    /// Image height in pixels.
    #[arg(long, allow_hyphen_values = true, value_name = "PIXELS", default_value_t = RenderParams::default().height, value_parser = parse_integer::<u32>)]
    pub height: u32,
    #[command(flatten)]
    pub look: LookArgs,
}

/// How images are stored: the PNG bit depth or the EXR precision, by `-o`'s extension.
#[derive(Debug, Args)]
pub struct EncodingArgs {
    /// Bits per channel of a PNG (and of a video's input): 8, dithered where the preset says, or
    /// 16 (round(65535 v), no dither needed) [default: 8].
    #[arg(long, value_name = "8|16",
          value_parser = PossibleValuesParser::new(["8", "16"]).map(|s| if s == "16" { 16u8 } else { 8 }))]
    pub bit_depth: Option<u8>,
    /// Precision of an EXR file's channels: half (16-bit float) or float (32-bit) [default: half].
    #[arg(long, value_name = "PRECISION", value_parser = named(&Precision::ALL, Precision::name))]
    pub exr_precision: Option<Precision>,
}

/// How the picture is made from the light: the preset, the ray caster's and the tone curve's
/// settings.
#[derive(Debug, Args)]
#[command(next_help_heading = "Camera and image")]
pub struct LookArgs {
    /// default: star placed from the gas, gas sculpted by it, hubble palette, faint sky, 224 globules, reddening, step 2/200, jittered samples, detail 1.7, metering, exposure 3.9, asinh stretch on each channel, linear output.
    /// thesis: step 2/200, midpoint samples, round(255 clamp(C)), no gamma.
    #[arg(long, default_value = Preset::default().name(), value_parser = named(&Preset::ALL, Preset::name))]
    pub preset: Preset,
    /// Distance between samples along a ray in cube units (the side is 2) [default: from the preset].
    #[arg(long, allow_hyphen_values = true, value_name = "S", value_parser = parse_finite)]
    pub step: Option<f32>,
    /// Multiplies the light before the tone curve (after the metering, where it is on) [default: from the preset].
    #[arg(long, allow_hyphen_values = true, value_name = "E", value_parser = parse_finite)]
    pub exposure: Option<f32>,
    /// Meter the light on the picture's own highlights before --exposure, as a camera meters a
    /// scene, so that every nebula's brightest fronts reach the top of the range: on, or off to
    /// take --exposure alone. A sequence is metered on its first frame, a skybox on the view
    /// from its eye to its target [default: from the preset: on, or off under thesis].
    #[arg(long, value_name = "ON|OFF", value_parser = PossibleValuesParser::new(["on", "off"]).map(|s| s == "on"))]
    pub meter: Option<bool>,
    /// Tone curve [default: from the preset].
    #[arg(long, value_name = "CURVE", value_parser = named(&ToneMap::ALL, ToneMap::name))]
    pub tone_map: Option<ToneMap>,
    /// Start each ray at a per-pixel fraction of a step (on) or at half a step (off) [default: from the preset].
    #[arg(long, value_name = "ON|OFF", value_parser = PossibleValuesParser::new(["on", "off"]).map(|s| s == "on"))]
    pub jitter: Option<bool>,
    /// Detail finer than the volume, added at every sample: ridged sheets that modulate the light
    /// and (twice as strongly) the dust, in [0, 3]; 0 turns it off [default: from the preset: 1.7, or 0 under thesis].
    #[arg(long, allow_hyphen_values = true, value_name = "AMOUNT", value_parser = parse_finite)]
    pub detail: Option<f32>,
    /// Ionization fronts evaluated at every sample from the interpolated depth, so rims are as
    /// thin as a sample, and shifted where the detail thickens the gas, by this many times its
    /// correlation length, in [0, 4]; 0 renders the bands baked per voxel, and a read emission
    /// volume always renders so [default: from the preset: 2, or 0 under thesis].
    #[arg(long, allow_hyphen_values = true, value_name = "AMOUNT", value_parser = parse_finite)]
    pub fronts: Option<f32>,
    /// How the dust reddens the gas's own light, in [0, 1]: each line meets the neutral gas's
    /// opacity times its A_λ/A_V (Cardelli, Clayton & Mathis 1989, R_V 3.1: 0.79 at [S II], 0.82
    /// at Hα, 1.12 at [O III]), so lanes and silhouettes are red at their edges; 0 dims every
    /// line alike [default: from the preset: 1, or 0 under thesis].
    #[arg(long, allow_hyphen_values = true, value_name = "AMOUNT", value_parser = parse_finite)]
    pub reddening: Option<f32>,
    /// How the CPU casts: slices (plane by plane across each ray's dominant axis, shear-warp:
    /// several times faster, as faithful; samples between the planes where a voxel is longer
    /// than --step; --jitter does not apply) or rays (ray by ray, the thesis's exact pixels and
    /// the reference). The GPU casts rays [default: from the preset: slices, or rays under
    /// thesis].
    #[arg(long, value_name = "CASTER", value_parser = named(&Caster::ALL, Caster::name))]
    pub caster: Option<Caster>,
    /// What lies behind the gas: faint (airglow and the Galaxy's diffuse Hα, dimmed and reddened
    /// by the nebula's dust) or black (for compositing) [default: faint; black under --preset thesis].
    #[arg(long, value_name = "SKY", value_parser = named(&Sky::ALL, Sky::name))]
    pub sky: Option<Sky>,
    /// Diffraction spikes on bright stars, as a telescope's struts make them: none, hst (four
    /// spikes) or jwst (six, and two fainter) [default: none].
    #[arg(long, value_name = "SPIKES", value_parser = named(&Spikes::ALL, Spikes::name))]
    pub spikes: Option<Spikes>,
    /// How a framed camera crops: fill (the nebula's structure fills the frame and runs past its
    /// edges, as photographs are cropped) or whole (the whole lit nebula inside the frame) [default: fill].
    #[arg(long, value_name = "FRAMING", value_parser = named(&Framing::ALL, Framing::name))]
    pub framing: Option<Framing>,
    /// Pixel encoding: srgb (what displays expect) or linear (the thesis) [default: from the preset].
    #[arg(long, value_name = "ENCODING", value_parser = PossibleValuesParser::new(["srgb", "linear"]).map(|s| s == "srgb"))]
    pub encoding: Option<bool>,
    /// Ordered (8x8 Bayer) dither before rounding to 8 bits, against banding in faint smooth gas;
    /// fixed per pixel, so frames of a still camera are identical [default: from the preset: on, or off under thesis].
    #[arg(long, value_name = "ON|OFF", value_parser = PossibleValuesParser::new(["on", "off"]).map(|s| s == "on"))]
    pub dither: Option<bool>,
}

#[derive(Debug, Args)]
#[command(next_help_heading = "Reporting")]
pub struct ReportArgs {
    /// Print nothing but errors: no progress bars.
    #[arg(short, long)]
    pub quiet: bool,
    /// Print each stage's wall time to stderr.
    #[arg(long)]
    pub timings: bool,
}

/// A value parser for one of a library enum's named values.
fn named<T: Copy + Send + Sync + 'static>(
    all: &'static [T],
    name: fn(T) -> &'static str,
) -> impl TypedValueParser<Value = T> {
    PossibleValuesParser::new(all.iter().map(|&v| name(v)))
        .map(move |s| *all.iter().find(|&&v| name(v) == s).expect("the parser accepts only listed names"))
}

/// A whole number of type `T`; one too large or negative is told so, with the type's range.
fn parse_integer<T: TryFrom<u128> + Bounded>(s: &str) -> Result<T, String> {
    let s = s.trim();
    let digits = s.strip_prefix('+').unwrap_or(s);
    if let Some(rest) = digits.strip_prefix('-')
        && !rest.is_empty()
        && rest.bytes().all(|b| b.is_ascii_digit())
    {
        return Err(format!("expected a whole number from 0 to {}, got a negative one", T::MAX));
    }
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return Err("expected a whole number".to_string());
    }
    match digits.parse::<u128>().ok().and_then(|v| T::try_from(v).ok()) {
        Some(v) => Ok(v),
        None => Err(format!("{} is too large; expected a whole number from 0 to {}", compact(s), T::MAX)),
    }
}

/// The integer types the command line reads, with their largest value for messages.
trait Bounded {
    const MAX: u64;
}

impl Bounded for u32 {
    const MAX: u64 = u32::MAX as u64;
}

impl Bounded for u64 {
    const MAX: u64 = u64::MAX;
}

impl Bounded for usize {
    const MAX: u64 = usize::MAX as u64;
}

/// A long run of digits cut to its first and last few, for a message.
fn compact(s: &str) -> String {
    if s.chars().count() <= 24 {
        return s.to_string();
    }
    let head: String = s.chars().take(10).collect();
    let tail: String = s.chars().rev().take(6).collect::<Vec<_>>().into_iter().rev().collect();
    format!("{head}...{tail} ({} characters)", s.chars().count())
}

fn parse_repeat(s: &str) -> Result<u32, String> {
    match parse_integer::<u32>(s) {
        Ok(v) if (1..=10_000).contains(&v) => Ok(v),
        _ => Err("expected a whole number from 1 to 10000".to_string()),
    }
}

/// Three sRGB hex colours to linear RGB.
fn parse_colours(s: &str) -> Result<[[f32; 3]; 3], String> {
    let expected =
        || "expected three sRGB hex colours RRGGBB,RRGGBB,RRGGBB (hydrogen, oxygen, sulfur)".to_string();
    let parts: Vec<&str> = s.split(',').map(|p| p.trim().trim_start_matches('#')).collect();
    if parts.len() != 3 {
        return Err(expected());
    }
    let mut out = [[0.0f32; 3]; 3];
    for (colour, part) in out.iter_mut().zip(parts) {
        if part.len() != 6 || !part.chars().all(|c| c.is_ascii_hexdigit()) {
            return Err(expected());
        }
        for (k, channel) in colour.iter_mut().enumerate() {
            let byte = u8::from_str_radix(&part[2 * k..2 * k + 2], 16).map_err(|_| expected())?;
            *channel = nebula::tonemap::srgb_decode(f32::from(byte) / 255.0);
        }
    }
    Ok(out)
}

/// One `--star`: placed from the gas (a cluster of this many), or given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StarArg {
    Auto(usize),
    At(Star),
}

fn parse_star(s: &str) -> Result<StarArg, String> {
    const EXPECTED: &str =
        "expected auto, auto:N (1 to 8), X,Y,Z or X,Y,Z,L with finite numbers and L in [0.001, 100]";
    if s == "auto" {
        return Ok(StarArg::Auto(1));
    }
    if let Some(count) = s.strip_prefix("auto:") {
        return match count.parse::<usize>() {
            Ok(n) if (1..=Star::MAX_COUNT).contains(&n) => Ok(StarArg::Auto(n)),
            _ => Err(EXPECTED.to_string()),
        };
    }
    let star = match s.split(',').count() {
        3 => s.parse::<Numbers<3>>().map(|Numbers([x, y, z])| Star::at(Vec3::new(x, y, z))),
        4 => s
            .parse::<Numbers<4>>()
            .map(|Numbers([x, y, z, reach])| Star { position: Vec3::new(x, y, z), reach }),
        _ => return Err(EXPECTED.to_string()),
    }
    .map_err(|why| if why.contains("out of range") { why } else { EXPECTED.to_string() })?;
    if !(star.reach >= Star::MIN_REACH && star.reach <= Star::MAX_REACH) {
        return Err(EXPECTED.to_string());
    }
    Ok(StarArg::At(star))
}

fn parse_finite(s: &str) -> Result<f32, String> {
    match s.trim().parse::<f32>() {
        Ok(v) if v.is_finite() => Ok(v),
        // A number typed in full but past f32's range (1e300) is not "not finite" to its writer.
        Ok(_) if s.trim().parse::<f64>().is_ok_and(f64::is_finite) => {
            Err(format!("{} is out of range; expected a number within ±3.4e38", compact(s.trim())))
        }
        _ => Err("expected a finite number".to_string()),
    }
}

/// `K` finite numbers written `a,b,c`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Numbers<const K: usize>(pub [f32; K]);

impl<const K: usize> FromStr for Numbers<K> {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let expected = || format!("expected {K} finite numbers separated by commas");
        let parts: Vec<&str> = s.split(',').collect();
        if parts.len() != K {
            return Err(expected());
        }
        let mut out = [0.0; K];
        for (slot, part) in out.iter_mut().zip(parts) {
            *slot = parse_finite(part).map_err(|why| {
                if why.contains("out of range") { format!("{why}, in each of the {K}") } else { expected() }
            })?;
        }
        Ok(Numbers(out))
    }
}

impl<const K: usize> fmt::Display for Numbers<K> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, v) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str(",")?;
            }
            write!(f, "{v}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn the_command_line_is_well_formed() {
        Cli::command().debug_assert();
    }

    #[test]
    fn numbers_parse_and_print() {
        assert_eq!("1,-2.5,3".parse::<Numbers<3>>(), Ok(Numbers([1.0, -2.5, 3.0])));
        assert!("1,2".parse::<Numbers<3>>().is_err());
        assert!("1,nan,3".parse::<Numbers<3>>().is_err());
        assert!("1,inf,3".parse::<Numbers<3>>().is_err());
        assert_eq!(Numbers([0.15, 0.4]).to_string(), "0.15,0.4");
    }

    #[test]
    fn integers_past_their_type_say_so() {
        assert_eq!(parse_integer::<u64>("18446744073709551615"), Ok(u64::MAX));
        let too_large = parse_integer::<u64>("18446744073709551616").unwrap_err();
        assert!(too_large.contains("is too large; expected a whole number from 0 to 18446744073709551615"));
        assert!(parse_integer::<u32>("-1").unwrap_err().contains("negative"));
        assert_eq!(parse_integer::<u32>("x").unwrap_err(), "expected a whole number");
        assert!(parse_finite("1e300").unwrap_err().contains("1e300 is out of range"));
        assert_eq!(parse_finite("nan").unwrap_err(), "expected a finite number");
    }

    // Fuzzing the number parsers: any text, and text near what they accept. They never panic,
    // and what they accept is in range and reads back as written.
    proptest::proptest! {
        #[test]
        fn the_number_parsers_never_panic_and_accept_only_valid_values(text in "\\PC{0,40}") {
            check_parsers(&text);
        }

        #[test]
        fn numbers_near_the_accepted_ones_are_parsed_or_refused(
            parts in proptest::collection::vec(
                proptest::prop_oneof![
                    proptest::num::f64::ANY.prop_map(|v| v.to_string()),
                    proptest::num::u64::ANY.prop_map(|v| v.to_string()),
                    proptest::num::i64::ANY.prop_map(|v| v.to_string()),
                    proptest::sample::select(vec!["auto", "auto:", "1e30", "-0", "+5", " 7 ", "..", "..=", ",", "0x10", "1_000", "#ff00ff"])
                        .prop_map(str::to_string),
                ],
                1..5,
            ),
            joiner in proptest::sample::select(vec![",", "..", "..=", ":", ""]),
        ) {
            check_parsers(&parts.join(joiner));
        }
    }

    use proptest::strategy::Strategy;

    fn check_parsers(text: &str) {
        if let Ok(v) = parse_integer::<u32>(text) {
            assert_eq!(text.trim().trim_start_matches('+').parse::<u32>(), Ok(v));
        }
        if let Ok(v) = parse_integer::<u64>(text) {
            assert_eq!(text.trim().trim_start_matches('+').parse::<u64>(), Ok(v));
        }
        if let Ok(v) = parse_finite(text) {
            assert!(v.is_finite(), "{text}: {v}");
        }
        if let Ok(v) = parse_repeat(text) {
            assert!((1..=10_000).contains(&v));
        }
        if let Ok(Numbers(values)) = text.parse::<Numbers<3>>() {
            assert!(values.iter().all(|v| v.is_finite()), "{text}");
        }
        if let Ok(StarArg::At(star)) = parse_star(text) {
            assert!(star.position.is_finite() && (Star::MIN_REACH..=Star::MAX_REACH).contains(&star.reach));
        }
        if let Ok(StarArg::Auto(n)) = parse_star(text) {
            assert!((1..=Star::MAX_COUNT).contains(&n));
        }
        if let Ok(range) = parse_frame_range(text) {
            assert!(range.end <= u64::from(u32::MAX) + 1);
        }
        if let Ok(colours) = parse_colours(text) {
            assert!(colours.iter().flatten().all(|c| (0.0..=1.0).contains(c)));
        }
        let _ = parse_number(text);
        let _ = parse_numbers(text);
    }
}
