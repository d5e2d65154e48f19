//! OpenVDB volumes (openvdb.org): file format version 224, the one OpenVDB 6 to 12 write, in the
//! layout of `openvdb/io/Archive.cc` (`Archive::writeHeader`, `Archive::writeGrid`), little-endian:
//!
//! - header: the magic `0x56444220` as 64 bits, the format version, the library version, a byte
//!   saying that the grids carry their offsets, a 36-character UUID; empty file metadata; the
//!   number of grids;
//! - per grid: its name, tree type (`Tree_float_5_4_3` or `Tree_vec3s_5_4_3`) and empty instance
//!   parent (`io/GridDescriptor.cc`); the offsets of its data, of its leaf buffers and of its end;
//!   its compression flags; its metadata (`MetaMap::writeMeta`); its transform
//!   (`math/Transform.cc`, a `UniformScaleTranslateMap` of `math/Maps.h`); its topology (the root's
//!   background, no tiles and its children, `tree/RootNode.h`; per internal node its child mask, an
//!   empty value mask and its tile values, `tree/InternalNode.h`; per leaf its value mask,
//!   `tree/LeafNode.h`); then each leaf's buffer, in the same depth-first order.
//!
//! Compression is `COMPRESS_ACTIVE_MASK` alone (`io/Compression.h`), what OpenVDB itself writes
//! for fog volumes without Blosc, since `Archive::setGridCompression` never zips them: a leaf
//! buffer holds its value mask, the flag `NO_MASK_OR_INACTIVE_VALS` and its active values only.
//!
//! A voxel is active where it is non-zero (for `vec3s`, where any of the three is); a leaf whose
//! voxels are all zero is not written, and inactive voxels read back as the background 0. Voxel
//! (i, j, k) is the volume's (x, y, z), centred at `-1 + (i + 0.5) * 2 / N` like the volume's own:
//! scale `2 / N`, translation `-1 + 1 / N`. Every grid has class `fog volume`.
//!
//! Density volumes give the float grids `hydrogen`, `oxygen`, `sulfur` and `neutral`; emission
//! volumes the float grid `density` (alpha) and the `vec3s` grid `emission` (r, g, b), in that
//! order in the file (readers that look grids up by name, such as pyopenvdb's `readAll`, list them
//! sorted by name instead).
//!
//! The file is streamed: one pass over the volume finds each grid's non-empty leaves and their
//! masks (64 bytes each), from which every offset follows; a second writes them leaf by leaf.
//! Nothing of the size of the volume is held besides it. A volume made slice by slice
//! ([`write_slices`]) is never held at all: both passes go slab by slab (eight slices, one leaf
//! deep), and as buffers follow OpenVDB's tree order (x slowest) rather than the slabs' (z
//! slowest), the second pass writes each leaf's buffer at its offset, known from the first. The
//! bytes are those [`write`] writes.

use std::fs::File;
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::os::unix::fs::FileExt;

use rayon::prelude::*;

use crate::grid::Volume;
use crate::io::nrrd::VolumeKind;
use crate::sys::progress::{Progress, Stage};

/// `OPENVDB_MAGIC`, "VDB " read as a little-endian integer, stored in 64 bits.
const MAGIC: i64 = 0x5644_4220;
/// `OPENVDB_FILE_VERSION_MULTIPASS_IO`.
const FILE_VERSION: u32 = 224;
/// The library version in the header. OpenVDB 10.0 writes format 224 in this layout; readers test
/// the version only to work around libraries before 6.1.
const LIBRARY_VERSION: [u32; 2] = [10, 0];
/// `io::COMPRESS_ACTIVE_MASK`: buffers hold only their active values.
const COMPRESS_ACTIVE_MASK: u32 = 0x2;
/// `io::NO_MASK_OR_INACTIVE_VALS`: every inactive value is the background.
const NO_MASK_OR_INACTIVE_VALS: u8 = 0;

/// Log2 of the side in voxels of the 5_4_3 tree's nodes: leaves, lower and upper internal nodes.
const LEAF_LOG2: u32 = 3;
const LOWER_LOG2: u32 = 4 + LEAF_LOG2;
const UPPER_LOG2: u32 = 5 + LOWER_LOG2;
/// Bytes of a node's mask: one bit per child or voxel.
const LEAF_MASK_BYTES: u64 = 512 / 8;
const LOWER_MASK_BYTES: u64 = 4096 / 8;
const UPPER_MASK_BYTES: u64 = 32768 / 8;
/// Leaves encoded per parallel task while writing buffers.
const LEAVES_PER_TASK: usize = 64;

/// What a grid's voxels are made of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Value {
    /// One channel of the volume.
    Float(usize),
    /// Channels 0, 1 and 2.
    Vec3,
}

impl Value {
    fn tree_type(self) -> &'static str {
        match self {
            Value::Float(_) => "Tree_float_5_4_3",
            Value::Vec3 => "Tree_vec3s_5_4_3",
        }
    }

    fn bytes(self) -> u64 {
        match self {
            Value::Float(_) => 4,
            Value::Vec3 => 12,
        }
    }

    /// Whether the voxel is active in this grid: non-zero (-0 counts as zero).
    #[inline]
    fn is_active(self, voxel: &[f32; 4]) -> bool {
        match self {
            Value::Float(c) => voxel[c] != 0.0,
            Value::Vec3 => voxel[0] != 0.0 || voxel[1] != 0.0 || voxel[2] != 0.0,
        }
    }

    #[inline]
    fn put(self, voxel: &[f32; 4], out: &mut Vec<u8>) {
        match self {
            Value::Float(c) => out.extend_from_slice(&voxel[c].to_le_bytes()),
            Value::Vec3 => voxel[..3].iter().for_each(|v| out.extend_from_slice(&v.to_le_bytes())),
        }
    }
}

/// One grid of a file: its name and what its voxels are.
#[derive(Debug, Clone, Copy)]
struct GridSpec {
    name: &'static str,
    value: Value,
}

const DENSITY_GRIDS: [GridSpec; 4] = [
    GridSpec { name: "hydrogen", value: Value::Float(0) },
    GridSpec { name: "oxygen", value: Value::Float(1) },
    GridSpec { name: "sulfur", value: Value::Float(2) },
    GridSpec { name: "neutral", value: Value::Float(3) },
];

const EMISSION_GRIDS: [GridSpec; 2] =
    [GridSpec { name: "density", value: Value::Float(3) }, GridSpec { name: "emission", value: Value::Vec3 }];

fn grid_specs(kind: VolumeKind) -> &'static [GridSpec] {
    match kind {
        VolumeKind::Density => &DENSITY_GRIDS,
        VolumeKind::Emission => &EMISSION_GRIDS,
    }
}

/// A non-empty 8³ leaf: its first voxel and which of its voxels are active. Bit `x << 6 | y << 3 |
/// z` of the mask is voxel (x, y, z) of the leaf (`LeafNode::coordToOffset`), so word `x` holds the
/// plane x and bit `y << 3 | z` within it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Leaf {
    origin: [u32; 3],
    mask: [u64; 8],
}

impl Leaf {
    fn active(&self) -> u64 {
        self.mask.iter().map(|w| u64::from(w.count_ones())).sum()
    }

    /// Bytes of the leaf's buffer ([`encode_leaf`]): its mask, the flag and its active values.
    fn buffer_bytes(&self, value: Value) -> u64 {
        LEAF_MASK_BYTES + 1 + self.active() * value.bytes()
    }

    /// The origin of the upper internal node (the root's child) that holds this leaf.
    fn upper(&self) -> [u32; 3] {
        self.origin.map(|c| c >> UPPER_LOG2 << UPPER_LOG2)
    }

    fn lower(&self) -> [u32; 3] {
        self.origin.map(|c| c >> LOWER_LOG2 << LOWER_LOG2)
    }

    /// Where the leaf sits among its lower node's 16³ children (`InternalNode::coordToOffset`).
    fn offset_in_lower(&self) -> usize {
        let [x, y, z] = self.origin.map(|c| ((c >> LEAF_LOG2) & 15) as usize);
        x << 8 | y << 4 | z
    }

    /// Where the leaf's lower node sits among its upper node's 32³ children.
    fn lower_offset_in_upper(&self) -> usize {
        let [x, y, z] = self.origin.map(|c| ((c >> LOWER_LOG2) & 31) as usize);
        x << 10 | y << 5 | z
    }

    /// The order OpenVDB keeps nodes in, which buffers must follow: the root's children by origin
    /// (x, then y, then z), then each internal node's children by offset.
    fn tree_order(&self) -> ([u32; 3], usize, usize) {
        (self.upper(), self.lower_offset_in_upper(), self.offset_in_lower())
    }

    /// The first and last active voxel along each axis, in index space; the leaf is not empty.
    fn active_bounds(&self) -> ([u32; 3], [u32; 3]) {
        // Word x is plane x; byte y of a word is row y; bit z of a byte is column z.
        let rows = self.mask.iter().fold(0, |a, w| a | w);
        let columns = (0..8).fold(0, |a, y| a | (rows >> (8 * y)) & 0xff);
        let span = |present: &dyn Fn(u32) -> bool| {
            let mut found = (0..8).filter(|&i| present(i));
            let first = found.next().unwrap_or(0);
            (first, found.last().unwrap_or(first))
        };
        let (x0, x1) = span(&|x| self.mask[x as usize] != 0);
        let (y0, y1) = span(&|y| (rows >> (8 * y)) & 0xff != 0);
        let (z0, z1) = span(&|z| columns & (1 << z) != 0);
        let [ox, oy, oz] = self.origin;
        ([ox + x0, oy + y0, oz + z0], [ox + x1, oy + y1, oz + z1])
    }
}

/// One grid to write: its spec and its leaves in tree order.
#[derive(Debug)]
struct GridPlan {
    spec: GridSpec,
    leaves: Vec<Leaf>,
}

impl GridPlan {
    fn active(&self) -> u64 {
        self.leaves.iter().map(Leaf::active).sum()
    }

    /// The bounding box of the active voxels, or `None` for an empty grid.
    fn active_bbox(&self) -> Option<([u32; 3], [u32; 3])> {
        self.leaves.iter().map(Leaf::active_bounds).reduce(|(lo, hi), (l, h)| {
            (std::array::from_fn(|a| lo[a].min(l[a])), std::array::from_fn(|a| hi[a].max(h[a])))
        })
    }

    /// How many upper and lower internal nodes the leaves need.
    fn internal_nodes(&self) -> (u64, u64) {
        let mut uppers = 0;
        let mut lowers = 0;
        for (i, leaf) in self.leaves.iter().enumerate() {
            let previous = i.checked_sub(1).map(|p| &self.leaves[p]);
            uppers += u64::from(previous.is_none_or(|p| p.upper() != leaf.upper()));
            lowers += u64::from(previous.is_none_or(|p| p.lower() != leaf.lower()));
        }
        (uppers, lowers)
    }

    /// Bytes of the topology, as [`write_topology`] writes it.
    fn topology_bytes(&self) -> u64 {
        let (uppers, lowers) = self.internal_nodes();
        // Buffer count, background, tile and child counts; per node its origin or masks and flag.
        4 + self.spec.value.bytes()
            + 8
            + uppers * (12 + 2 * UPPER_MASK_BYTES + 1)
            + lowers * (2 * LOWER_MASK_BYTES + 1)
            + self.leaves.len() as u64 * LEAF_MASK_BYTES
    }

    /// Bytes of the leaf buffers: per leaf its mask, the flag and the active values.
    fn buffer_bytes(&self) -> u64 {
        self.leaves.iter().map(|leaf| leaf.buffer_bytes(self.spec.value)).sum()
    }
}

/// Writes `volume` as an OpenVDB file of the grids `kind` calls for. `out` must be at the start
/// of the file: the grids' offsets count from the first byte written.
pub fn write(
    out: &mut impl Write,
    volume: &Volume,
    kind: VolumeKind,
    progress: &dyn Progress,
) -> io::Result<()> {
    let n = volume.size();
    check_side(n)?;
    let specs = grid_specs(kind);
    let side = n.div_ceil(1 << LEAF_LOG2);
    let slabs = side as u64;
    // One unit per slab of leaves in the scan, and as many again per grid written.
    progress.start(Stage::Write, slabs * (1 + specs.len() as u64));
    let slab_of = |kz: usize| {
        let (z0, z1) = (kz << LEAF_LOG2, ((kz + 1) << LEAF_LOG2).min(n));
        &volume.voxels()[volume.index(0, 0, z0)..volume.index(0, 0, z1 - 1) + n * n]
    };
    let slabs_found: Vec<_> = (0..side)
        .into_par_iter()
        .map(|kz| {
            let found = scan_slab(n, specs, kz, slab_of(kz));
            progress.advance(1);
            found
        })
        .collect();
    let (plans, hash) = plan(specs, slabs_found);
    let uuid = uuid(hash, n, kind);
    let value_at = |x: usize, y: usize, z: usize| volume.voxel(x, y, z);
    let buffers = |sink: &mut Sink<_>, plan: &GridPlan| write_buffers(sink, plan, &value_at, progress, slabs);
    write_grids(out, n, &plans, &uuid, buffers)?;
    progress.finish();
    Ok(())
}

/// Refuses a side whose coordinates OpenVDB's 32-bit indices cannot hold.
fn check_side(n: usize) -> io::Result<()> {
    if i32::try_from(n).is_err() {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("a volume of side {n} has coordinates beyond OpenVDB's 32-bit range"),
        ));
    }
    Ok(())
}

/// Bytes [`write_slices`] holds at most for a volume of side `n`: per thread a slab of eight
/// slices, a slice's noise plane and the slab's leaf masks; and per grid and leaf (counting
/// every leaf, as if none were empty) its mask and origin, twice while they are gathered and
/// sorted, and where its buffer goes.
pub fn slices_bytes(n: usize, kind: VolumeKind) -> Option<u64> {
    let grids = grid_specs(kind).len() as u64;
    let n = u64::try_from(n).ok()?;
    let side = n.div_ceil(1 << LEAF_LOG2);
    let per_thread =
        n.checked_mul(n)?.checked_mul(8 * 16 + 4)?.checked_add(side * side * grids * LEAF_MASK_BYTES)?;
    let slabs = per_thread.checked_mul(rayon::current_num_threads() as u64)?;
    let per_leaf = 2 * std::mem::size_of::<Leaf>() + std::mem::size_of::<(usize, usize, u64)>();
    let leaves = side.checked_pow(3)?.checked_mul(grids)?;
    slabs.checked_add(leaves.checked_mul(per_leaf as u64)?)
}

/// Writes a volume made slice by slice as [`write`] writes it whole (the same bytes), holding a
/// slab of eight slices per thread and each grid's leaf masks: `make(z, slice, scratch)` fills
/// slice z (x fastest), and is called twice per slice. `out` must be a fresh, empty file: the
/// leaf buffers are written at their offsets.
pub fn write_slices<S: Default + Send>(
    out: &mut BufWriter<File>,
    n: usize,
    kind: VolumeKind,
    make: impl Fn(usize, &mut [[f32; 4]], &mut S) + Sync,
    progress: &dyn Progress,
) -> io::Result<()> {
    check_side(n)?;
    if out.stream_position()? != 0 {
        return Err(io::Error::other("internal error: a streamed VDB starts at the file's first byte"));
    }
    let specs = grid_specs(kind);
    let side = n.div_ceil(1 << LEAF_LOG2);
    // One unit per slab in each pass.
    progress.start(Stage::Write, 2 * side as u64);
    let fill = |kz: usize, slab: &mut Vec<[f32; 4]>, scratch: &mut S| {
        let (z0, z1) = (kz << LEAF_LOG2, ((kz + 1) << LEAF_LOG2).min(n));
        slab.resize((z1 - z0) * n * n, [0.0; 4]);
        for (z, slice) in (z0..z1).zip(slab.chunks_exact_mut(n * n)) {
            make(z, slice, scratch);
        }
    };
    let slabs_found: Vec<_> = (0..side)
        .into_par_iter()
        .map_init(
            || (Vec::new(), S::default()),
            |(slab, scratch), kz| {
                fill(kz, slab, scratch);
                let found = scan_slab(n, specs, kz, slab);
                progress.advance(1);
                found
            },
        )
        .collect();
    let (plans, hash) = plan(specs, slabs_found);
    let uuid = uuid(hash, n, kind);
    // Everything but the buffers, in order, with room left for them.
    let mut regions = Vec::with_capacity(plans.len());
    write_grids(out, n, &plans, &uuid, |sink: &mut Sink<_>, plan: &GridPlan| {
        regions.push(sink.position);
        sink.skip(plan.buffer_bytes())
    })?;
    out.flush()?;
    let end = out.stream_position()?;
    let file = out.get_ref();
    file.set_len(end)?;
    // Each slab's leaves, with where their buffers go.
    let mut by_slab: Vec<Vec<(usize, usize, u64)>> = vec![Vec::new(); side];
    for (g, (plan, &start)) in plans.iter().zip(&regions).enumerate() {
        let mut at = start;
        for (i, leaf) in plan.leaves.iter().enumerate() {
            by_slab[leaf.origin[2] as usize >> LEAF_LOG2].push((g, i, at));
            at += leaf.buffer_bytes(plan.spec.value);
        }
    }
    (0..side).into_par_iter().try_for_each_init(
        || (Vec::new(), S::default(), Vec::new()),
        |(slab, scratch, bytes), kz| {
            fill(kz, slab, scratch);
            let z0 = kz << LEAF_LOG2;
            let value_at = |x: usize, y: usize, z: usize| slab[((z - z0) * n + y) * n + x];
            for &(g, i, at) in &by_slab[kz] {
                bytes.clear();
                encode_leaf(&plans[g].leaves[i], plans[g].spec.value, &value_at, bytes);
                file.write_all_at(bytes, at)?;
            }
            progress.advance(1);
            Ok::<_, io::Error>(())
        },
    )?;
    progress.finish();
    Ok(())
}

/// The first pass's result, slab by slab in order: every grid's non-empty leaves in tree order,
/// and a hash of the voxels (in slab order, so that it does not depend on the thread count).
fn plan(specs: &[GridSpec], slabs: Vec<(Vec<Vec<Leaf>>, [u64; 4])>) -> (Vec<GridPlan>, [u64; 4]) {
    let mut leaves = vec![Vec::new(); specs.len()];
    let mut hash = [0xcbf2_9ce4_8422_2325; 4];
    for (slab_leaves, slab_hash) in slabs {
        for (all, found) in leaves.iter_mut().zip(slab_leaves) {
            all.extend(found);
        }
        for (h, s) in hash.iter_mut().zip(slab_hash) {
            *h = mix(*h ^ s);
        }
    }
    let plans = specs
        .iter()
        .zip(leaves)
        .map(|(&spec, mut leaves)| {
            leaves.sort_unstable_by_key(Leaf::tree_order);
            GridPlan { spec, leaves }
        })
        .collect();
    (plans, hash)
}

/// The non-empty leaves of slab `kz` (the voxels of its slices, x fastest, then y, then z) for
/// each grid, and the slab's hash.
fn scan_slab(n: usize, specs: &[GridSpec], kz: usize, slab: &[[f32; 4]]) -> (Vec<Vec<Leaf>>, [u64; 4]) {
    let side = n.div_ceil(1 << LEAF_LOG2);
    let per_grid = side * side;
    let mut masks = vec![[0u64; 8]; specs.len() * per_grid];
    // FNV-1a on each channel's bits, four lanes at once.
    let mut lanes = [0xcbf2_9ce4_8422_2325u64; 4];
    let z0 = kz << LEAF_LOG2;
    for (dz, slice) in slab.chunks_exact(n * n).enumerate() {
        let z = z0 + dz;
        for (y, row) in slice.chunks_exact(n).enumerate() {
            let bit = 1u64 << ((y & 7) << 3 | (z & 7));
            let leaf_row = (y >> LEAF_LOG2) * side;
            for (x, voxel) in row.iter().enumerate() {
                for (lane, v) in lanes.iter_mut().zip(voxel) {
                    *lane = (*lane ^ u64::from(v.to_bits())).wrapping_mul(0x0100_0000_01b3);
                }
                let leaf = leaf_row + (x >> LEAF_LOG2);
                for (g, spec) in specs.iter().enumerate() {
                    if spec.value.is_active(voxel) {
                        masks[g * per_grid + leaf][x & 7] |= bit;
                    }
                }
            }
        }
    }
    let leaves = masks
        .chunks(per_grid)
        .map(|grid| {
            grid.iter()
                .enumerate()
                .filter(|(_, mask)| mask.iter().any(|&w| w != 0))
                .map(|(i, &mask)| Leaf {
                    origin: [(i % side) << 3, (i / side) << 3, z0].map(|c| c as u32),
                    mask,
                })
                .collect()
        })
        .collect();
    (leaves, lanes)
}

/// SplitMix64's finaliser: spreads every input bit over the output.
fn mix(mut h: u64) -> u64 {
    h ^= h >> 30;
    h = h.wrapping_mul(0xbf58_476d_1ce4_e5b9);
    h ^= h >> 27;
    h = h.wrapping_mul(0x94d0_49bb_1331_11eb);
    h ^ (h >> 31)
}

/// The header's UUID, from the volume's content rather than at random, so that the same volume
/// gives the same file and readers that cache by UUID still tell different ones apart. Marked as
/// an RFC 9562 version 8 (custom) UUID. It must be well formed: OpenVDB 10 parses it with Boost,
/// whose failure leaves the stream unreadable and the file seemingly without grids.
fn uuid(hash: [u64; 4], n: usize, kind: VolumeKind) -> [u8; 36] {
    let tag = n as u64 ^ (kind as u64) << 62;
    let high = mix(hash[0] ^ mix(hash[2] ^ tag));
    let low = mix(hash[1] ^ mix(hash[3] ^ tag.rotate_left(32)));
    let mut bytes = [0u8; 16];
    bytes[..8].copy_from_slice(&high.to_be_bytes());
    bytes[8..].copy_from_slice(&low.to_be_bytes());
    bytes[6] = (bytes[6] & 0x0f) | 0x80;
    bytes[8] = (bytes[8] & 0x3f) | 0x80;
    let mut text = [0u8; 36];
    let mut at = 0;
    for (i, byte) in bytes.iter().enumerate() {
        if matches!(i, 4 | 6 | 8 | 10) {
            text[at] = b'-';
            at += 1;
        }
        for nibble in [byte >> 4, byte & 15] {
            text[at] = b"0123456789ABCDEF"[nibble as usize];
            at += 1;
        }
    }
    text
}

/// A writer that knows how many bytes it has taken, and gathers small writes.
struct Sink<'a, W: Write> {
    out: &'a mut W,
    buffer: Vec<u8>,
    position: u64,
}

impl<'a, W: Write> Sink<'a, W> {
    const FLUSH_AT: usize = 1 << 20;

    fn new(out: &'a mut W) -> Self {
        Sink { out, buffer: Vec::with_capacity(Self::FLUSH_AT + 4096), position: 0 }
    }

    fn put(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.buffer.extend_from_slice(bytes);
        self.position += bytes.len() as u64;
        if self.buffer.len() >= Self::FLUSH_AT {
            self.flush()?;
        }
        Ok(())
    }

    fn flush(&mut self) -> io::Result<()> {
        self.out.write_all(&self.buffer)?;
        self.buffer.clear();
        Ok(())
    }

    /// Leaves `len` bytes to be written later, at their offsets.
    fn skip(&mut self, len: u64) -> io::Result<()>
    where
        W: Seek,
    {
        self.flush()?;
        let len = i64::try_from(len).map_err(io::Error::other)?;
        self.out.seek(SeekFrom::Current(len))?;
        self.position += len as u64;
        Ok(())
    }

    /// Fails where the bytes written disagree with the offsets announced before them.
    fn expect_at(&self, position: u64, what: &str) -> io::Result<()> {
        if self.position == position {
            Ok(())
        } else {
            Err(io::Error::other(format!(
                "internal error: {what} ends at byte {}, but the grid's offsets say {position}",
                self.position
            )))
        }
    }
}

/// Appends a string as OpenVDB stores it (`writeString`): its length in 32 bits, then its bytes.
fn put_string(out: &mut Vec<u8>, text: &str) {
    out.extend_from_slice(&(text.len() as u32).to_le_bytes());
    out.extend_from_slice(text.as_bytes());
}

/// A grid's metadata (`MetaMap::writeMeta`): a count, then per entry its name, its type name, the
/// value's size in 32 bits and the value. Entries come sorted by name, as OpenVDB keeps them.
fn grid_metadata(plan: &GridPlan) -> Vec<u8> {
    let mut entries: Vec<(&str, &str, Vec<u8>)> = Vec::new();
    let string = |s: &str| s.as_bytes().to_vec();
    entries.push(("class", "string", string("fog volume")));
    entries.push(("creator", "string", string(concat!("nebula ", env!("CARGO_PKG_VERSION")))));
    // The statistics OpenVDB adds on writing, for readers that show a grid before loading it.
    if let Some((lo, hi)) = plan.active_bbox() {
        let vec3i = |v: [u32; 3]| v.iter().flat_map(|&c| (c as i32).to_le_bytes()).collect();
        entries.push(("file_bbox_max", "vec3i", vec3i(hi)));
        entries.push(("file_bbox_min", "vec3i", vec3i(lo)));
    }
    entries.push(("file_compression", "string", string("active values")));
    entries.push(("file_voxel_count", "int64", (plan.active() as i64).to_le_bytes().to_vec()));
    entries.push(("is_local_space", "bool", vec![0]));
    entries.push(("name", "string", string(plan.spec.name)));
    if plan.spec.value == Value::Vec3 {
        // Colours do not turn with the transform.
        entries.push(("vector_type", "string", string("invariant")));
    }
    let mut out = Vec::new();
    out.extend_from_slice(&(entries.len() as u32).to_le_bytes());
    for (name, type_name, value) in entries {
        put_string(&mut out, name);
        put_string(&mut out, type_name);
        out.extend_from_slice(&(value.len() as u32).to_le_bytes());
        out.extend_from_slice(&value);
    }
    out
}

/// The transform (`Transform::write`): the map's type name, then `ScaleTranslateMap::write`'s
/// translation, scale, voxel size, inverse scale, its square and its half, each three doubles.
fn transform(n: usize) -> Vec<u8> {
    let scale = 2.0 / n as f64;
    // The centre of voxel 0, computed as the NRRD writer does.
    let translation = -1.0 + 1.0 / n as f64;
    let inverse = 1.0 / scale;
    let mut out = Vec::new();
    put_string(&mut out, "UniformScaleTranslateMap");
    for v in [translation, scale, scale.abs(), inverse, inverse * inverse, inverse / 2.0] {
        for _ in 0..3 {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

/// Writes every grid: descriptor and offsets, compression, metadata, transform, topology and
/// buffers, which `buffers(sink, plan)` writes (or leaves room for) where each grid's belong.
fn write_grids<W: Write>(
    out: &mut W,
    n: usize,
    plans: &[GridPlan],
    uuid: &[u8; 36],
    mut buffers: impl FnMut(&mut Sink<W>, &GridPlan) -> io::Result<()>,
) -> io::Result<()> {
    let mut sink = Sink::new(out);
    let mut header = Vec::new();
    header.extend_from_slice(&MAGIC.to_le_bytes());
    header.extend_from_slice(&FILE_VERSION.to_le_bytes());
    for v in LIBRARY_VERSION {
        header.extend_from_slice(&v.to_le_bytes());
    }
    // The grids carry offsets, so a reader can seek to one grid by name.
    header.push(1);
    header.extend_from_slice(uuid);
    // No file metadata.
    header.extend_from_slice(&0u32.to_le_bytes());
    header.extend_from_slice(&(plans.len() as i32).to_le_bytes());
    sink.put(&header)?;

    let transform = transform(n);
    for plan in plans {
        let mut descriptor = Vec::new();
        put_string(&mut descriptor, plan.spec.name);
        put_string(&mut descriptor, plan.spec.value.tree_type());
        put_string(&mut descriptor, "");
        let metadata = grid_metadata(plan);
        let grid_pos = sink.position + descriptor.len() as u64 + 24;
        let block_pos = grid_pos + 4 + metadata.len() as u64 + transform.len() as u64 + plan.topology_bytes();
        let end_pos = block_pos + plan.buffer_bytes();
        for pos in [grid_pos, block_pos, end_pos] {
            descriptor.extend_from_slice(&(pos as i64).to_le_bytes());
        }
        descriptor.extend_from_slice(&COMPRESS_ACTIVE_MASK.to_le_bytes());
        sink.put(&descriptor)?;
        sink.put(&metadata)?;
        sink.put(&transform)?;
        write_topology(&mut sink, plan)?;
        sink.expect_at(block_pos, "the topology")?;
        buffers(&mut sink, plan)?;
        sink.expect_at(end_pos, "the leaf buffers")?;
    }
    sink.flush()
}

/// The tree's topology: `Tree`, `RootNode` and, depth first, `InternalNode` and `LeafNode`'s
/// `writeTopology`. Internal nodes have no active tiles and all their tile values are the
/// background, so mask compression leaves each node's values as the one flag byte.
fn write_topology<W: Write>(sink: &mut Sink<W>, plan: &GridPlan) -> io::Result<()> {
    let leaves = &plan.leaves;
    // One buffer per leaf, then the background 0.
    sink.put(&1i32.to_le_bytes())?;
    sink.put(&vec![0; plan.spec.value.bytes() as usize])?;
    let (uppers, _) = plan.internal_nodes();
    sink.put(&0u32.to_le_bytes())?;
    sink.put(&(uppers as u32).to_le_bytes())?;
    let mut upper_start = 0;
    while upper_start < leaves.len() {
        let upper = leaves[upper_start].upper();
        let upper_end = upper_start + leaves[upper_start..].partition_point(|l| l.upper() == upper);
        let in_upper = &leaves[upper_start..upper_end];
        for c in upper {
            sink.put(&(c as i32).to_le_bytes())?;
        }
        let mut children = vec![0u64; (UPPER_MASK_BYTES / 8) as usize];
        for leaf in in_upper {
            let offset = leaf.lower_offset_in_upper();
            children[offset >> 6] |= 1 << (offset & 63);
        }
        put_node_masks(sink, &children)?;
        let mut lower_start = 0;
        while lower_start < in_upper.len() {
            let lower = in_upper[lower_start].lower();
            let lower_end = lower_start + in_upper[lower_start..].partition_point(|l| l.lower() == lower);
            let in_lower = &in_upper[lower_start..lower_end];
            let mut children = vec![0u64; (LOWER_MASK_BYTES / 8) as usize];
            for leaf in in_lower {
                let offset = leaf.offset_in_lower();
                children[offset >> 6] |= 1 << (offset & 63);
            }
            put_node_masks(sink, &children)?;
            for leaf in in_lower {
                put_mask(sink, &leaf.mask)?;
            }
            lower_start = lower_end;
        }
        upper_start = upper_end;
    }
    Ok(())
}

/// An internal node's child mask, its value mask (no active tiles) and its values' flag.
fn put_node_masks<W: Write>(sink: &mut Sink<W>, children: &[u64]) -> io::Result<()> {
    put_mask(sink, children)?;
    sink.put(&vec![0; children.len() * 8])?;
    sink.put(&[NO_MASK_OR_INACTIVE_VALS])
}

/// A node mask as `NodeMask::save` writes it: its 64-bit words in order.
fn put_mask<W: Write>(sink: &mut Sink<W>, words: &[u64]) -> io::Result<()> {
    let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
    sink.put(&bytes)
}

/// Every leaf's buffer in tree order (`LeafNode::writeBuffers` with mask compression), encoded
/// in parallel a batch at a time so that memory stays a few batches of leaves.
fn write_buffers<W: Write, F: Fn(usize, usize, usize) -> [f32; 4] + Sync>(
    sink: &mut Sink<W>,
    plan: &GridPlan,
    value_at: &F,
    progress: &dyn Progress,
    units: u64,
) -> io::Result<()> {
    let value = plan.spec.value;
    let total = plan.leaves.len() as u64;
    let mut done = 0u64;
    let mut reported = 0u64;
    for batch in plan.leaves.chunks(LEAVES_PER_TASK * rayon::current_num_threads().max(1) * 4) {
        let encoded: Vec<Vec<u8>> = batch
            .par_chunks(LEAVES_PER_TASK)
            .map(|leaves| {
                let mut out = Vec::new();
                for leaf in leaves {
                    encode_leaf(leaf, value, value_at, &mut out);
                }
                out
            })
            .collect();
        for bytes in &encoded {
            sink.put(bytes)?;
        }
        done += batch.len() as u64;
        let due = units * done / total;
        progress.advance(due - reported);
        reported = due;
    }
    progress.advance(units - reported);
    Ok(())
}

/// One leaf's buffer: its value mask, the flag that every inactive value is the background, then
/// its active values in mask order.
fn encode_leaf<F: Fn(usize, usize, usize) -> [f32; 4]>(
    leaf: &Leaf,
    value: Value,
    value_at: &F,
    out: &mut Vec<u8>,
) {
    out.reserve(leaf.buffer_bytes(value) as usize);
    for word in leaf.mask {
        out.extend_from_slice(&word.to_le_bytes());
    }
    out.push(NO_MASK_OR_INACTIVE_VALS);
    let [ox, oy, oz] = leaf.origin.map(|c| c as usize);
    for (x, &word) in leaf.mask.iter().enumerate() {
        let mut bits = word;
        while bits != 0 {
            let bit = bits.trailing_zeros() as usize;
            bits &= bits - 1;
            value.put(&value_at(ox + x, oy + (bit >> 3), oz + (bit & 7)), out);
        }
    }
}

#[cfg(test)]
mod tests {
    use std::collections::HashMap;
    use std::path::Path;
    use std::process::Command;
    use std::sync::OnceLock;
    use std::sync::atomic::{AtomicU64, Ordering};

    use super::*;
    use crate::io::{AtomicFile, write_file};
    use crate::{EmissionParams, GasParams, Silent};

    /// A volume of side `n` with zero and non-zero regions in each channel.
    fn pattern(n: usize) -> Volume {
        let mut volume = Volume::try_zeroed(n).unwrap();
        for z in 0..n {
            for y in 0..n {
                for x in 0..n {
                    let h = (x * 7 + y * 13 + z * 29) % 11;
                    let i = volume.index(x, y, z);
                    let v = &mut volume.voxels_mut()[i];
                    // A ball with holes: the leaves far from it are empty.
                    let d2 = [x, y, z].iter().map(|&c| (c as i64 - 6).pow(2)).sum::<i64>();
                    if d2 < 36 && h != 3 {
                        v[0] = 0.25 + h as f32 * 0.125;
                    }
                    // Nothing below z = 10: the first slab of leaves is empty; zero where x + y = 0.
                    if z >= 10 && h % 2 == 0 {
                        v[1] = (x + y) as f32 / 7.0;
                    }
                    // Everywhere but the plane x = 9.
                    if x != 9 {
                        v[3] = 1.0 + (x * y * z % 5) as f32;
                    }
                }
            }
        }
        // One voxel in the corner's partial leaf, and a negative zero, which is zero.
        let corner = volume.index(n - 1, n - 2, n - 3);
        volume.voxels_mut()[corner][2] = 3.5e-7;
        let elsewhere = volume.index(2, 3, 4);
        volume.voxels_mut()[elsewhere][2] = -0.0;
        volume
    }

    fn to_bytes(volume: &Volume, kind: VolumeKind) -> Vec<u8> {
        let mut out = Vec::new();
        write(&mut out, volume, kind, &Silent).unwrap();
        out
    }

    fn u32_at(bytes: &[u8], at: usize) -> u32 {
        u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap())
    }

    fn u64_at(bytes: &[u8], at: usize) -> u64 {
        u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap())
    }

    fn string_at(bytes: &[u8], at: &mut usize) -> String {
        let len = u32_at(bytes, *at) as usize;
        let text = String::from_utf8(bytes[*at + 4..*at + 4 + len].to_vec()).unwrap();
        *at += 4 + len;
        text
    }

    /// A grid descriptor as a reader finds it.
    #[derive(Debug)]
    struct Descriptor {
        name: String,
        tree_type: String,
        grid_pos: u64,
        block_pos: u64,
        end_pos: u64,
        /// Where the offsets end.
        after: u64,
    }

    /// Walks the grid descriptors as `File::readGridDescriptors` does, from each grid's end to
    /// the next one.
    fn descriptors(bytes: &[u8]) -> Vec<Descriptor> {
        let header = 8 + 4 + 8 + 1 + 36;
        assert_eq!(u32_at(bytes, header), 0, "file metadata");
        let count = u32_at(bytes, header + 4);
        let mut at = header + 8;
        let mut found = Vec::new();
        for _ in 0..count {
            let name = string_at(bytes, &mut at);
            let tree_type = string_at(bytes, &mut at);
            assert_eq!(string_at(bytes, &mut at), "", "instance parent of {name}");
            let [grid_pos, block_pos, end_pos] = [0, 8, 16].map(|o| u64_at(bytes, at + o));
            found.push(Descriptor { name, tree_type, grid_pos, block_pos, end_pos, after: at as u64 + 24 });
            at = end_pos as usize;
        }
        assert_eq!(at, bytes.len(), "the last grid ends the file");
        found
    }

    #[test]
    fn header_descriptors_and_buffers_follow_the_layout() {
        let mut volume = Volume::try_zeroed(12).unwrap();
        let at = volume.index(9, 2, 3);
        volume.voxels_mut()[at][0] = 1.5;
        volume.voxels_mut()[0][1] = 2.0;
        let bytes = to_bytes(&volume, VolumeKind::Density);

        assert_eq!(&bytes[..8], &[0x20, 0x42, 0x44, 0x56, 0, 0, 0, 0]);
        assert_eq!(u32_at(&bytes, 8), 224);
        assert_eq!([u32_at(&bytes, 12), u32_at(&bytes, 16)], [10, 0]);
        assert_eq!(bytes[20], 1, "grids carry offsets");
        let uuid = std::str::from_utf8(&bytes[21..57]).unwrap();
        let groups: Vec<usize> = uuid.split('-').map(str::len).collect();
        assert_eq!(groups, [8, 4, 4, 4, 12], "{uuid}");
        assert!(uuid.chars().all(|c| c == '-' || c.is_ascii_digit() || c.is_ascii_uppercase()), "{uuid}");
        assert_eq!(&uuid[14..15], "8", "version 8 UUID: {uuid}");

        let grids = descriptors(&bytes);
        let names: Vec<&str> = grids.iter().map(|g| g.name.as_str()).collect();
        assert_eq!(names, ["hydrogen", "oxygen", "sulfur", "neutral"]);
        for grid in &grids {
            assert_eq!(grid.tree_type, "Tree_float_5_4_3");
            assert_eq!(grid.grid_pos, grid.after, "{}: the grid starts after its offsets", grid.name);
            assert_eq!(u32_at(&bytes, grid.grid_pos as usize), COMPRESS_ACTIVE_MASK);
            assert!(grid.block_pos <= grid.end_pos);
        }

        // Hydrogen: one leaf at (8, 0, 0); voxel (1, 2, 3) in it is bit 1 << 6 | 2 << 3 | 3 = 83.
        let hydrogen = &grids[0];
        let mut mask = [0u8; 64];
        mask[8..16].copy_from_slice(&(1u64 << 19).to_le_bytes());
        let block = hydrogen.block_pos as usize;
        assert_eq!(&bytes[block - 64..block], &mask, "the topology ends with the leaf's mask");
        assert_eq!(&bytes[block..block + 64], &mask, "the buffer starts with the leaf's mask");
        assert_eq!(bytes[block + 64], NO_MASK_OR_INACTIVE_VALS);
        assert_eq!(&bytes[block + 65..block + 69], &1.5f32.to_le_bytes());
        assert_eq!(hydrogen.end_pos as usize, block + 69, "one active value, nothing more");
        // Oxygen: voxel (0, 0, 0) alone, bit 0 of the leaf at the origin.
        let oxygen = &grids[1];
        let block = oxygen.block_pos as usize;
        assert_eq!(u64_at(&bytes, block), 1);
        assert_eq!(&bytes[block + 65..block + 69], &2.0f32.to_le_bytes());
        // Sulfur is empty: a root with neither tiles nor children, and no buffers.
        let sulfur = &grids[2];
        let block = sulfur.block_pos as usize;
        assert_eq!(sulfur.end_pos, sulfur.block_pos);
        assert_eq!(&bytes[block - 16..block], &[1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]);
    }

    #[test]
    fn the_file_depends_on_the_content_only() {
        let volume = pattern(11);
        let bytes = to_bytes(&volume, VolumeKind::Emission);
        assert_eq!(bytes, to_bytes(&volume, VolumeKind::Emission));
        let mut changed = volume.clone();
        changed.voxels_mut()[5][3] += 1.0;
        let other = to_bytes(&changed, VolumeKind::Emission);
        assert_eq!(bytes.len(), other.len());
        assert_ne!(&bytes[21..57], &other[21..57], "a different volume gets a different UUID");
        let grids = descriptors(&bytes);
        let names: Vec<&str> = grids.iter().map(|g| g.name.as_str()).collect();
        assert_eq!(names, ["density", "emission"]);
        assert_eq!(grids[1].tree_type, "Tree_vec3s_5_4_3");
    }

    #[test]
    fn leaves_follow_openvdbs_node_order() {
        let leaf = |origin| Leaf { origin, mask: [1; 8] };
        let mut leaves = vec![
            leaf([4096, 0, 0]),
            leaf([0, 4096, 0]),
            leaf([0, 0, 128]),
            leaf([8, 0, 0]),
            leaf([0, 0, 8]),
            leaf([0, 0, 0]),
        ];
        leaves.sort_unstable_by_key(Leaf::tree_order);
        let origins: Vec<[u32; 3]> = leaves.iter().map(|l| l.origin).collect();
        // Roots' children by (x, y, z); inside a node x is the slowest offset.
        assert_eq!(origins, [[0, 0, 0], [0, 0, 8], [8, 0, 0], [0, 0, 128], [0, 4096, 0], [4096, 0, 0]]);
        let plan = GridPlan { spec: DENSITY_GRIDS[0], leaves };
        assert_eq!(plan.internal_nodes(), (3, 4));
        assert_eq!(plan.active(), 6 * 8);
        // Each leaf has voxels (x, 0, 0) for every x.
        assert_eq!(plan.active_bbox(), Some(([0, 0, 0], [4096 + 7, 4096, 128])));
    }

    #[derive(Default)]
    struct Recorder {
        started: AtomicU64,
        total: AtomicU64,
        advanced: AtomicU64,
        finished: AtomicU64,
    }

    impl Progress for Recorder {
        fn start(&self, stage: Stage, total: u64) {
            assert_eq!(stage, Stage::Write);
            self.started.fetch_add(1, Ordering::Relaxed);
            self.total.store(total, Ordering::Relaxed);
        }
        fn advance(&self, units: u64) {
            self.advanced.fetch_add(units, Ordering::Relaxed);
        }
        fn finish(&self) {
            self.finished.fetch_add(1, Ordering::Relaxed);
        }
    }

    #[test]
    fn progress_runs_from_start_to_its_total() {
        let recorder = Recorder::default();
        write(&mut Vec::new(), &pattern(20), VolumeKind::Density, &recorder).unwrap();
        assert_eq!(recorder.started.load(Ordering::Relaxed), 1);
        // Three slabs of leaves, scanned once and written once per grid.
        assert_eq!(recorder.total.load(Ordering::Relaxed), 3 * 5);
        assert_eq!(recorder.advanced.load(Ordering::Relaxed), 3 * 5);
        assert_eq!(recorder.finished.load(Ordering::Relaxed), 1);
    }

    /// [`write_slices`] of `volume`'s slices, read back.
    fn streamed_bytes(volume: &Volume, kind: VolumeKind, progress: &dyn Progress) -> Vec<u8> {
        let n = volume.size();
        let file = tempfile::tempfile().unwrap();
        let mut out = BufWriter::new(file);
        let made = AtomicU64::new(0);
        let make = |z: usize, slice: &mut [[f32; 4]], _: &mut ()| {
            made.fetch_add(1, Ordering::Relaxed);
            slice.copy_from_slice(&volume.voxels()[volume.index(0, 0, z)..][..n * n]);
        };
        write_slices(&mut out, n, kind, make, progress).unwrap();
        // Each slice is made once per pass, and nothing else is asked for.
        assert_eq!(made.load(Ordering::Relaxed), 2 * n as u64);
        let mut file = out.into_inner().unwrap();
        let mut bytes = Vec::new();
        file.seek(SeekFrom::Start(0)).unwrap();
        io::Read::read_to_end(&mut file, &mut bytes).unwrap();
        bytes
    }

    #[test]
    fn slices_are_written_as_the_whole_volume() {
        // One slab and a partial one, five with the last partial, and leaves under two lower
        // nodes (past 128 voxels), whose buffers interleave the slabs' most.
        for n in [9, 33, 136] {
            let volume = pattern(n);
            let kinds: &[VolumeKind] =
                if n > 100 { &[VolumeKind::Density] } else { &[VolumeKind::Density, VolumeKind::Emission] };
            for &kind in kinds {
                let whole = to_bytes(&volume, kind);
                assert_eq!(streamed_bytes(&volume, kind, &Silent), whole, "side {n}, {kind:?}");
            }
        }
        // An empty volume has empty grids, streamed or not.
        let empty = Volume::try_zeroed(12).unwrap();
        assert_eq!(
            streamed_bytes(&empty, VolumeKind::Emission, &Silent),
            to_bytes(&empty, VolumeKind::Emission)
        );
        // Two passes of three slabs.
        let recorder = Recorder::default();
        streamed_bytes(&pattern(20), VolumeKind::Density, &recorder);
        assert_eq!(recorder.total.load(Ordering::Relaxed), 2 * 3);
        assert_eq!(recorder.advanced.load(Ordering::Relaxed), 2 * 3);
        assert_eq!(recorder.finished.load(Ordering::Relaxed), 1);
    }

    #[test]
    fn a_streamed_file_must_start_empty() {
        let mut out = BufWriter::new(tempfile::tempfile().unwrap());
        out.write_all(b"x").unwrap();
        let make = |_: usize, _: &mut [[f32; 4]], _: &mut ()| {};
        let error = write_slices(&mut out, 8, VolumeKind::Density, make, &Silent).unwrap_err();
        assert!(error.to_string().contains("first byte"), "{error}");
    }

    struct Failing;

    impl Write for Failing {
        fn write(&mut self, _: &[u8]) -> io::Result<usize> {
            Err(io::Error::other("disk full"))
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn write_errors_are_returned_and_files_committed() {
        let error = write(&mut Failing, &pattern(8), VolumeKind::Density, &Silent).unwrap_err();
        assert_eq!(error.to_string(), "disk full");

        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("v.vdb");
        let volume = pattern(9);
        write_file(AtomicFile::create(&path).unwrap(), write, &volume, VolumeKind::Emission, &Silent)
            .unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), to_bytes(&volume, VolumeKind::Emission));
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "no temporary file is left");
    }

    /// Reads every grid with pyopenvdb. Per grid: a line of `key=value` fields, the voxels of
    /// [0, n)³ from `copyToArray` (x fastest, as the volume stores them; NaN where it wrote none),
    /// and the active voxels' coordinates and values as its iterator gives them.
    const READER: &str = r#"
import sys
import numpy as np
import pyopenvdb as vdb

path, out, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
grids, file_meta = vdb.readAll(path)
print("file_meta=" + str(len(file_meta)))
def text(v):
    if isinstance(v, (tuple, list)):
        return " ".join(text(x) for x in v)
    return repr(v) if isinstance(v, float) else str(v)
for i, g in enumerate(grids):
    vec = g.valueTypeName == "vec3s"
    dense = np.full((n, n, n, 3) if vec else (n, n, n), np.nan, dtype=np.float32)
    g.copyToArray(dense)
    order = (2, 1, 0, 3) if vec else (2, 1, 0)
    np.ascontiguousarray(dense.transpose(order)).tofile("%s/%d.dense" % (out, i))
    coords, values, tiles = [], [], 0
    for item in g.citerOnValues():
        if item.count != 1:
            tiles += 1
            continue
        coords.extend(item.min)
        values.extend(item.value if vec else (item.value,))
    np.array(coords, dtype=np.int32).tofile("%s/%d.coords" % (out, i))
    np.array(values, dtype=np.float32).tofile("%s/%d.values" % (out, i))
    t, meta = g.transform, g.metadata
    fields = [
        ("name", g.name), ("grid", type(g).__name__), ("class", g.gridClass),
        ("background", g.background), ("voxel_size", t.voxelSize()),
        ("first_centre", t.indexToWorld((0, 0, 0))), ("last_centre", t.indexToWorld((n - 1,) * 3)),
        ("active", g.activeVoxelCount()), ("leaves", g.leafCount()), ("tiles", tiles),
        ("bbox", g.evalActiveVoxelBoundingBox()),
        ("file_voxel_count", meta.get("file_voxel_count", "-")),
        ("file_bbox_min", meta.get("file_bbox_min", "-")), ("file_bbox_max", meta.get("file_bbox_max", "-")),
        ("vector_type", meta.get("vector_type", "-")), ("is_local_space", meta.get("is_local_space", "-")),
    ]
    print("\t".join(k + "=" + text(v) for k, v in fields))
"#;

    /// A grid as pyopenvdb read it.
    #[derive(Debug)]
    struct ReadGrid {
        fields: HashMap<String, String>,
        dense: Vec<f32>,
        coords: Vec<[i32; 3]>,
        values: Vec<f32>,
    }

    impl ReadGrid {
        fn field(&self, key: &str) -> &str {
            self.fields.get(key).unwrap_or_else(|| panic!("no {key} in {:?}", self.fields))
        }

        fn numbers(&self, key: &str) -> Vec<f64> {
            self.field(key).split(' ').map(|v| v.parse().unwrap()).collect()
        }
    }

    /// The first Python that has pyopenvdb and numpy: the one on the PATH, then Debian's.
    fn python() -> Option<&'static str> {
        static FOUND: OnceLock<Option<&'static str>> = OnceLock::new();
        *FOUND.get_or_init(|| {
            ["python3", "/usr/bin/python3"].into_iter().find(|python| {
                Command::new(python)
                    .args(["-c", "import pyopenvdb, numpy"])
                    .output()
                    .is_ok_and(|o| o.status.success())
            })
        })
    }

    /// Reads the file with pyopenvdb, or reports the skip and gives `None` where none is here.
    fn read_back(test: &str, path: &Path, n: usize) -> Option<Vec<ReadGrid>> {
        let Some(python) = python() else {
            let reason = "no python3 with pyopenvdb and numpy (tried python3 and /usr/bin/python3)";
            nebula_testkit::skip(test, reason, nebula_testkit::REQUIRE_OPENVDB);
            return None;
        };
        let dir = tempfile::tempdir().unwrap();
        let output = Command::new(python)
            .args(["-c", READER])
            .arg(path)
            .arg(dir.path())
            .arg(n.to_string())
            .output()
            .unwrap();
        let stdout = String::from_utf8(output.stdout).unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(output.status.success(), "pyopenvdb failed:\n{stdout}\n{stderr}");
        let mut lines = stdout.lines();
        assert_eq!(lines.next(), Some("file_meta=0"));
        let floats = |name: String| -> Vec<f32> {
            let bytes = std::fs::read(dir.path().join(name)).unwrap();
            bytes.chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect()
        };
        let grids = lines
            .enumerate()
            .map(|(i, line)| {
                let fields = line
                    .split('\t')
                    .map(|f| {
                        let (k, v) = f.split_once('=').unwrap();
                        (k.to_string(), v.to_string())
                    })
                    .collect();
                let coords = std::fs::read(dir.path().join(format!("{i}.coords"))).unwrap();
                let coords = coords
                    .chunks_exact(12)
                    .map(|c| {
                        std::array::from_fn(|a| i32::from_le_bytes(c[a * 4..a * 4 + 4].try_into().unwrap()))
                    })
                    .collect();
                ReadGrid {
                    fields,
                    dense: floats(format!("{i}.dense")),
                    coords,
                    values: floats(format!("{i}.values")),
                }
            })
            .collect();
        Some(grids)
    }

    /// Checks what pyopenvdb read against the volume, voxel by voxel.
    fn check(grids: &[ReadGrid], volume: &Volume, kind: VolumeKind) {
        let n = volume.size();
        let specs = grid_specs(kind);
        assert_eq!(grids.len(), specs.len());
        for spec in specs {
            let found: Vec<&ReadGrid> = grids.iter().filter(|g| g.field("name") == spec.name).collect();
            assert_eq!(found.len(), 1, "one grid named {}", spec.name);
            let grid = found[0];
            let what = format!("{} of a {n}³ volume", spec.name);
            let (type_name, channels, background) = match spec.value {
                Value::Float(_) => ("FloatGrid", 1, "0.0"),
                Value::Vec3 => ("Vec3SGrid", 3, "0.0 0.0 0.0"),
            };
            assert_eq!(grid.field("grid"), type_name, "{what}");
            assert_eq!(grid.field("class"), "fog volume", "{what}");
            assert_eq!(grid.field("background"), background, "{what}");
            assert_eq!(grid.field("is_local_space"), "False", "{what}");
            let vector_type = if spec.value == Value::Vec3 { "invariant" } else { "-" };
            assert_eq!(grid.field("vector_type"), vector_type, "{what}");

            assert_eq!(grid.numbers("voxel_size"), [2.0 / n as f64; 3], "{what}");
            for (key, i) in [("first_centre", 0), ("last_centre", n - 1)] {
                let expected = -1.0 + (i as f64 + 0.5) * 2.0 / n as f64;
                let centre = volume.centre(i, i, i);
                for (axis, got) in grid.numbers(key).into_iter().enumerate() {
                    assert!((got - expected).abs() < 1e-12, "{what}: {key} {got}, expected {expected}");
                    assert!((got - f64::from(centre[axis])).abs() < 1e-6, "{what}: {key} against the volume");
                }
            }

            let mut active = vec![false; n * n * n];
            let mut leaves = std::collections::BTreeSet::new();
            let (mut lo, mut hi) = ([n; 3], [0; 3]);
            for z in 0..n {
                for y in 0..n {
                    for x in 0..n {
                        if spec.value.is_active(&volume.voxel(x, y, z)) {
                            active[volume.index(x, y, z)] = true;
                            leaves.insert([x / 8, y / 8, z / 8]);
                            lo = [lo[0].min(x), lo[1].min(y), lo[2].min(z)];
                            hi = [hi[0].max(x), hi[1].max(y), hi[2].max(z)];
                        }
                    }
                }
            }
            let count = active.iter().filter(|&&a| a).count();
            assert_eq!(grid.field("active"), count.to_string(), "{what}: active voxels");
            assert_eq!(grid.field("file_voxel_count"), count.to_string(), "{what}");
            assert_eq!(grid.field("leaves"), leaves.len().to_string(), "{what}: only non-empty leaves");
            assert_eq!(grid.field("tiles"), "0", "{what}");
            if count > 0 {
                let bbox = format!("{} {} {} {} {} {}", lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]);
                assert_eq!(grid.field("bbox"), bbox, "{what}");
                assert_eq!(format!("{} {}", grid.field("file_bbox_min"), grid.field("file_bbox_max")), bbox);
            } else {
                assert_eq!(grid.field("file_bbox_min"), "-", "{what}");
            }

            // Every voxel of the cube, active or not, has the volume's value, bit for bit
            // (zero for a voxel that is zero, whose sign is not kept).
            assert_eq!(grid.dense.len(), n * n * n * channels, "{what}");
            let first_channel = match spec.value {
                Value::Float(c) => c,
                Value::Vec3 => 0,
            };
            for (i, voxel) in volume.voxels().iter().enumerate() {
                for c in 0..channels {
                    let (got, expected) = (grid.dense[i * channels + c], voxel[first_channel + c]);
                    assert!(
                        got.to_bits() == expected.to_bits() || (got == 0.0 && expected == 0.0),
                        "{what}: voxel {i} channel {c} reads {got}, expected {expected}"
                    );
                }
            }
            // The active voxels are exactly the non-zero ones, and hold their values.
            let mut seen = vec![false; n * n * n];
            assert_eq!(grid.values.len(), grid.coords.len() * channels, "{what}");
            for (k, &[x, y, z]) in grid.coords.iter().enumerate() {
                let [x, y, z] = [x, y, z].map(|c| usize::try_from(c).ok().filter(|&c| c < n).unwrap());
                let i = volume.index(x, y, z);
                assert!(active[i] && !seen[i], "{what}: ({x}, {y}, {z}) is active");
                seen[i] = true;
                for c in 0..channels {
                    assert_eq!(grid.values[k * channels + c], volume.voxel(x, y, z)[first_channel + c]);
                }
            }
            assert_eq!(seen, active, "{what}: active voxels");
        }
    }

    fn write_and_check(test: &str, volume: &Volume, kind: VolumeKind) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("v.vdb");
        write_file(AtomicFile::create(&path).unwrap(), write, volume, kind, &Silent).unwrap();
        if let Some(grids) = read_back(test, &path, volume.size()) {
            check(&grids, volume, kind);
        }
    }

    #[test]
    fn pyopenvdb_reads_a_pattern_voxel_for_voxel() {
        let volume = pattern(20);
        write_and_check("pyopenvdb_reads_a_pattern_voxel_for_voxel", &volume, VolumeKind::Density);
        write_and_check("pyopenvdb_reads_a_pattern_voxel_for_voxel", &volume, VolumeKind::Emission);
    }

    #[test]
    fn pyopenvdb_reads_an_empty_volume_as_empty_grids() {
        let volume = Volume::try_zeroed(9).unwrap();
        write_and_check("pyopenvdb_reads_an_empty_volume_as_empty_grids", &volume, VolumeKind::Density);
        write_and_check("pyopenvdb_reads_an_empty_volume_as_empty_grids", &volume, VolumeKind::Emission);
    }

    #[test]
    fn pyopenvdb_reads_generated_gas_and_baked_emission() {
        let test = "pyopenvdb_reads_generated_gas_and_baked_emission";
        let density = crate::generate(&GasParams { size: 24, ..GasParams::default() }, &Silent).unwrap();
        let emission = crate::bake(&density, &EmissionParams::default(), &Silent).unwrap();
        write_and_check(test, &density.0, VolumeKind::Density);
        write_and_check(test, &emission.0, VolumeKind::Emission);
    }

    #[test]
    fn pyopenvdb_reads_leaves_under_several_root_children() {
        // Coordinates past 4096 need more than one child of the root, which no volume that fits in
        // memory has: the grids are given as plans, with values from a formula.
        let origins = [[4096, 0, 0], [0, 4096, 8], [4232, 4096, 4096], [8, 0, 0], [0, 0, 128], [0, 0, 0]];
        let mut seed = 7u64;
        let mut leaves: Vec<Leaf> = origins
            .iter()
            .map(|&origin| Leaf {
                origin,
                mask: std::array::from_fn(|_| {
                    seed = mix(seed);
                    seed
                }),
            })
            .collect();
        leaves.sort_unstable_by_key(Leaf::tree_order);
        let value_at = |x: usize, y: usize, z: usize| {
            [(x * 3 + y * 5 + z * 7) as f32 + 0.5, -(x as f32) - 1.0, y as f32 * 0.25, 1.0]
        };
        let plans = [
            GridPlan { spec: GridSpec { name: "far", value: Value::Float(0) }, leaves: leaves.clone() },
            GridPlan { spec: GridSpec { name: "wide", value: Value::Vec3 }, leaves: leaves.clone() },
        ];
        let mut bytes = Vec::new();
        let buffers = |sink: &mut Sink<_>, plan: &GridPlan| write_buffers(sink, plan, &value_at, &Silent, 1);
        write_grids(&mut bytes, 8, &plans, &uuid([1, 2, 3, 4], 8, VolumeKind::Density), buffers).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("far.vdb");
        std::fs::write(&path, &bytes).unwrap();
        let Some(grids) = read_back("pyopenvdb_reads_leaves_under_several_root_children", &path, 8) else {
            return;
        };
        let mut expected: Vec<([i32; 3], [f32; 4])> = Vec::new();
        for leaf in &leaves {
            for b in 0..512 {
                if leaf.mask[b >> 6] & (1 << (b & 63)) != 0 {
                    let [x, y, z] = [b >> 6, (b >> 3) & 7, b & 7];
                    let c = [
                        leaf.origin[0] as usize + x,
                        leaf.origin[1] as usize + y,
                        leaf.origin[2] as usize + z,
                    ];
                    expected.push((c.map(|v| v as i32), value_at(c[0], c[1], c[2])));
                }
            }
        }
        expected.sort_by_key(|e| e.0);
        for (plan, grid) in plans.iter().zip(["far", "wide"]) {
            let grid = grids.iter().find(|g| g.field("name") == grid).unwrap_or_else(|| panic!("{grids:?}"));
            assert_eq!(grid.field("active"), expected.len().to_string());
            assert_eq!(grid.field("leaves"), leaves.len().to_string());
            let channels = plan.spec.value.bytes() as usize / 4;
            let mut got: Vec<([i32; 3], Vec<f32>)> = grid
                .coords
                .iter()
                .zip(grid.values.chunks_exact(channels))
                .map(|(&c, v)| (c, v.to_vec()))
                .collect();
            got.sort_by_key(|g| g.0);
            let want: Vec<([i32; 3], Vec<f32>)> =
                expected.iter().map(|(c, v)| (*c, v[..channels].to_vec())).collect();
            assert_eq!(got, want, "{}", plan.spec.name);
        }
    }
}
