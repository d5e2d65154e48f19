//! How much memory a job needs, so that a front end can refuse it before allocating anything.

use crate::error::{Error, Result, human_bytes};
use crate::grid::volume_bytes;
use crate::io::nrrd::VolumeKind;
use crate::render::fast::RenderVolume;
use crate::render::image_bytes;

/// What a job holds at its peak, per voxel of its volumes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Peak {
    /// One `f32` volume (generating or reading a density, or reading an emission volume to export).
    OneVolume,
    /// A density and an emission volume at once, the sweep's boxes and the stars' combined
    /// optical depths (baking).
    TwoVolumes,
    /// An emission volume and its compact copy for the fast ray caster.
    VolumeAndRenderCopy,
    /// A density, the stars' combined optical depths (one `f32` a voxel) and the compact copy of
    /// both for the fast caster's render-time fronts.
    DensityAndFrontsCopy,
    /// A density kept to be baked again (an animation moving its stars) beside a copy of it
    /// going through the bake and [`Peak::DensityAndFrontsCopy`] or [`Peak::VolumeAndRenderCopy`].
    Rebaking,
    /// The volumes streamed by slice (`bake::streamed`): each voxel's opacity and depth while the
    /// stars are swept, then the depths released as the fast caster's copy fills (held beside it
    /// where pages cannot be released), and the slices in flight, two per thread; or, exporting
    /// the light to OpenVDB, the depths beside the writer's slabs and leaves.
    Streamed,
    /// Only slices in flight, two per thread (the gas made and written slice by slice).
    Slices,
    /// A volume of this kind written slab by slab to OpenVDB (`io::vdb::write_slices`): a slab
    /// of eight slices per thread and every grid's leaves.
    VdbSlabs(VolumeKind),
    /// A density going through the physical model's bake for this many stars
    /// (`bake::photoionization`): its per-voxel fields and one star's octant boxes.
    Ionizing(usize),
}

/// Refuses a job, before it allocates, whose peak (the largest of its `phases` on volumes of
/// side `size`, with an image of `image`) exceeds the memory available now (`sys::sysmem`).
/// `what` names the input that sets the size (`--size 512`), for the one-line refusal.
pub fn check_fits(
    size: usize,
    phases: &[Peak],
    image: Option<(u32, u32)>,
    what: impl Fn() -> String,
) -> Result<()> {
    check_fits_in(crate::sys::sysmem::available_bytes(), size, phases, image, what)
}

/// [`check_fits`] against `available` bytes (none known: no refusal). The refusal names the
/// image size, not `what`, where the pixels take most of the memory: a 16384² still of a 32³ gas
/// is too large for its pixels, not its volume.
fn check_fits_in(
    available: Option<u64>,
    size: usize,
    phases: &[Peak],
    image: Option<(u32, u32)>,
    what: impl Fn() -> String,
) -> Result<()> {
    let peak =
        |image| phases.iter().map(|&p| job_bytes(size, p, image)).try_fold(0u64, |m, b| Some(m.max(b?)));
    let Some(need) = peak(image) else {
        return Err(Error::refused(format!(
            "{}: the volumes would need more memory than any machine has",
            what()
        )));
    };
    let volumes = peak(None).unwrap_or(need);
    let pixels = need.saturating_sub(volumes);
    // Counted in pixels, not as a width and height: a skybox's faces come as one long row.
    let (culprit, share) = match image {
        Some((w, h)) if pixels > volumes => (
            format!("the image size ({:.1} megapixels)", f64::from(w) * f64::from(h) / 1e6),
            format!(", {} of it for the pixels,", human_bytes(pixels)),
        ),
        _ => (what(), String::new()),
    };
    match available {
        Some(available) if need > available => Err(Error::refused(format!(
            "{culprit}: the job needs {} of memory{share} but only {} is available",
            human_bytes(need),
            human_bytes(available)
        ))),
        _ => Ok(()),
    }
}

/// A density, its depths toward the stars and the fast caster's copy of both.
fn fronts_copy(size: usize) -> Option<u64> {
    let volume = volume_bytes(size)?;
    volume.checked_add(volume / 4)?.checked_add(RenderVolume::bytes_with_fronts(size)?)
}

/// Peak bytes of a job on volumes of side `size` that optionally renders an image of
/// `(width, height)` (linear pixels plus the encoded copy, counted at 16 bits a channel, the
/// deeper of the two PNG depths). `None` means it overflows, which no machine can hold.
pub fn job_bytes(size: usize, peak: Peak, image: Option<(u32, u32)>) -> Option<u64> {
    let volume = volume_bytes(size)?;
    let volumes = match peak {
        Peak::OneVolume => volume,
        Peak::TwoVolumes => volume.checked_mul(2)?.checked_add(sweep_bytes(size)?)?,
        Peak::VolumeAndRenderCopy => volume.checked_add(RenderVolume::bytes(size)?)?,
        Peak::DensityAndFrontsCopy => fronts_copy(size)?,
        Peak::Ionizing(stars) => volume.checked_add(ionizing_bytes(size, stars)?)?,
        Peak::Streamed => {
            let n = u64::try_from(size).ok()?;
            let sweeping = n.checked_pow(3)?.checked_mul(8)?;
            let copy = RenderVolume::bytes(size)?;
            // Without madvise the released depths stay resident until the bake ends.
            let filling =
                if cfg!(target_os = "linux") { copy } else { copy.checked_add(n.checked_pow(3)? * 4)? };
            let writing_vdb = n
                .checked_pow(3)?
                .checked_mul(4)?
                .checked_add(crate::io::vdb::slices_bytes(size, VolumeKind::Emission)?)?;
            sweeping.max(filling).checked_add(slices_bytes(size)?)?.max(writing_vdb)
        }
        Peak::Slices => slices_bytes(size)?,
        Peak::VdbSlabs(kind) => crate::io::vdb::slices_bytes(size, kind)?,
        Peak::Rebaking => {
            let baking = (volume.checked_mul(2)?.checked_add(sweep_bytes(size)?)?).max(fronts_copy(size)?);
            volume.checked_add(baking)?.checked_add(RenderVolume::bytes(size)?)?
        }
    };
    let image = match image {
        Some((w, h)) => image_bytes(w, h).checked_add((u64::from(w) * u64::from(h)).checked_mul(6)?)?,
        None => 0,
    };
    volumes.checked_add(image)
}

/// Slices in flight, two per thread, 16 bytes a voxel each.
fn slices_bytes(size: usize) -> Option<u64> {
    let n = u64::try_from(size).ok()?;
    n.checked_mul(n)?.checked_mul(32 * rayon::current_num_threads() as u64)
}

/// The physical bake's buffers beside the density: per voxel the hydrogen density, four neutral
/// fractions (the state, the step's start, the mean and the next mean), one flux per star, the
/// other stars' rates (with several) and the survival (4 bytes each); and one star's octant boxes,
/// five `f32` a voxel with a ghost layer (mean opacity, opacity, and the three results).
fn ionizing_bytes(size: usize, stars: usize) -> Option<u64> {
    let n = u64::try_from(size).ok()?;
    let per_voxel = 4 * (6 + stars as u64 + u64::from(stars > 1));
    let boxes = n.checked_add(1)?.checked_pow(3)?.checked_mul(20)?;
    n.checked_pow(3)?.checked_mul(per_voxel)?.checked_add(boxes)
}

/// The sweep's buffers at their peak: the smallest scaled depth over the stars so far (one `f32`
/// a voxel), and the octants' windows, two layers of opacity and mean opacity each, with ghosts
/// (32 bytes over a padded slice's area, all octants together).
fn sweep_bytes(size: usize) -> Option<u64> {
    let n = u64::try_from(size).ok()?;
    let padded = n.checked_add(2)?;
    padded.checked_pow(2)?.checked_mul(32)?.checked_add(n.checked_pow(3)?.checked_mul(4)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_refusal_names_the_image_where_it_takes_most_of_the_memory() {
        let size = || "--size".to_string();
        let phases = [Peak::TwoVolumes];
        let big_image = check_fits_in(Some(1 << 30), 32, &phases, Some((16384, 16384)), size).unwrap_err();
        let said = big_image.to_string();
        assert!(said.starts_with("the image size (268.4 megapixels): the job needs"), "{said}");
        assert!(said.contains("of it for the pixels, but only 1.0 GiB is available"), "{said}");
        let big_gas = check_fits_in(Some(1 << 30), 512, &phases, Some((64, 48)), size).unwrap_err();
        assert!(big_gas.to_string().starts_with("--size: the job needs"), "{big_gas}");
        assert!(check_fits_in(Some(1 << 30), 32, &phases, Some((64, 48)), size).is_ok());
        assert!(check_fits_in(None, 512, &phases, Some((16384, 16384)), size).is_ok());
    }

    #[test]
    fn counts_every_buffer() {
        // Two 256^3 volumes of 16-byte voxels: 512 MiB, the depths' 4 bytes a voxel over 256^3
        // and the sweep's windows; a 1024x768 image: 12 MiB, and 4.5 for its 16-bit copy.
        let bake = (512 << 20) + 32 * 258u64.pow(2) + (64 << 20);
        assert_eq!(job_bytes(256, Peak::TwoVolumes, None), Some(bake));
        assert_eq!(job_bytes(256, Peak::TwoVolumes, Some((1024, 768))), Some(bake + 1024 * 768 * 22));
        // The render copy is 8 bytes a voxel plus a cache line of padding per row and slice.
        let copy = job_bytes(256, Peak::VolumeAndRenderCopy, None).unwrap() - (256 << 20);
        assert!(copy > 128 << 20 && copy < 136 << 20, "{copy}");
        // With fronts: the depths' 4 bytes a voxel, and the copy holds 2 more for each.
        let fronts = job_bytes(256, Peak::DensityAndFrontsCopy, None).unwrap() - (256 << 20) - (64 << 20);
        assert!(fronts > 160 << 20 && fronts < 170 << 20, "{fronts}");
        assert_eq!(job_bytes(usize::MAX / 2, Peak::OneVolume, None), None);
        // The physical bake: 6 fields and 1 flux at 4 bytes a voxel, 20 bytes of boxes over 257^3.
        let ionizing = job_bytes(256, Peak::Ionizing(1), None).unwrap() - (256 << 20);
        assert_eq!(ionizing, 28 * 256u64.pow(3) + 20 * 257u64.pow(3));
        assert!(job_bytes(256, Peak::Ionizing(3), None) > job_bytes(256, Peak::Ionizing(1), None));
        // Streamed: 8 bytes a voxel, sweeping or filling the caster's copy, and the slices in
        // flight; under a quarter of what holding the volumes whole takes.
        let streamed = job_bytes(1024, Peak::Streamed, None).unwrap();
        let copy = RenderVolume::bytes(1024).unwrap();
        let threads = rayon::current_num_threads() as u64;
        // Exporting to OpenVDB, the depths beside the writer's slabs and leaves, which only many
        // threads make the larger.
        let vdb_writing =
            1024u64.pow(3) * 4 + job_bytes(1024, Peak::VdbSlabs(VolumeKind::Emission), None).unwrap();
        #[cfg(target_os = "linux")]
        assert_eq!(streamed, (copy + 32 * threads * 1024 * 1024).max(vdb_writing));
        assert_eq!(job_bytes(1024, Peak::Slices, None), Some(32 * threads * 1024 * 1024));
        // With the few threads of a desktop, whose slices are small beside the volumes.
        if threads <= 16 {
            assert!(
                job_bytes(512, Peak::Streamed, None).unwrap() * 4
                    < job_bytes(512, Peak::TwoVolumes, None).unwrap()
            );
        }
        // OpenVDB's slabs: per thread eight slices, a noise plane and the slab's four grids' leaf
        // masks; and at most one leaf per 512 voxels per grid, its mask and origin (80 bytes)
        // twice and its offset (24): under 1.5 bytes a voxel for the four grids of a density.
        let vdb = job_bytes(1024, Peak::VdbSlabs(VolumeKind::Density), None).unwrap();
        let per_thread = 132 * 1024 * 1024 + 128 * 128 * 4 * 64;
        assert_eq!(vdb, per_thread * threads + 128u64.pow(3) * 4 * (2 * 80 + 24));
        assert!(vdb < 1024u64.pow(3) * 3 / 2 + per_thread * threads);
        assert!(vdb_writing > 1024u64.pow(3) * 4);
    }
}
