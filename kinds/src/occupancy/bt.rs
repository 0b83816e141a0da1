//! OctoMap's binary `.bt` format, written and read exactly as OctoMap 1.9
//! does, so octovis and every OctoMap reader open our maps.
//!
//! Layout: the text header (first line `# Octomap OcTree binary file`, then
//! `id OcTree`, `size N`, `res R`, `data`), then the maximum-likelihood tree
//! in depth-first pre-order from the root. Each inner node is two bytes
//! (children 0-3, then 4-7), two bits per child at bits `2i` and `2i + 1`:
//! `00` unknown, `01` free leaf, `10` occupied leaf, `11` inner node; the
//! inner children follow in child order. The tree is pruned by state first
//! (eight leaf children of one state become one leaf, as `writeBinary`'s
//! `toMaxLikelihood` + `prune`), and `size` is the node count: the root plus
//! every non-`00` child entry.

use crate::occupancy::block::{BLOCK_BITS, BLOCK_DEPTH, LeafBlock, voxel_index};
use crate::occupancy::key::{TREE_DEPTH, VoxelKey};
use crate::occupancy::map::{Leaf, OccupancyMap, prefix_key};
use crate::occupancy::sensor_model::SensorModel;
use std::fmt;
use std::io::{BufRead, Read, Write};
use std::path::Path;

/// First line of every `.bt` file.
pub const BT_HEADER: &str = "# Octomap OcTree binary file";

/// Most bytes the text header may take (comments included): the header is read
/// line by line, and a file without a `data` line (or without any newline, as
/// `/dev/zero`) must not make the reader buffer it all.
pub const MAX_HEADER_BYTES: u64 = 64 * 1024;

/// Why a `.bt` stream could not be read or written.
#[derive(Debug)]
pub enum BtError {
    /// Writing failed.
    Io(std::io::Error),
    /// Reading failed at byte `offset` of the stream.
    Read {
        /// Bytes of the stream consumed before the failing read.
        offset: u64,
        /// The operating system's reason.
        source: std::io::Error,
    },
    /// The first line is not [`BT_HEADER`].
    NotAnOctomapFile(String),
    /// The header lacks `id`, `size`, `res` or `data`.
    MissingField(&'static str),
    /// A header value does not parse.
    BadField {
        /// Field name.
        field: &'static str,
        /// Its text.
        value: String,
        /// Line of the header (1-based).
        line: usize,
    },
    /// The header is longer than [`MAX_HEADER_BYTES`] without a `data` line.
    HeaderTooLong {
        /// The limit, bytes.
        limit: u64,
    },
    /// The tree type is not `OcTree` (e.g. a `ColorOcTree`).
    UnsupportedTreeType(String),
    /// The data ends inside the tree.
    Truncated {
        /// Byte offset (from the start of the stream) where the data ended.
        offset: u64,
    },
    /// Inner nodes nest below the leaf depth (16).
    TooDeep {
        /// Byte offset of the inner node that would be at depth 16.
        offset: u64,
    },
    /// The header's `size` does not match the nodes in the data: the tree ends
    /// with fewer nodes, or already holds more at `offset` (the reader stops
    /// there rather than read on).
    SizeMismatch {
        /// `size` in the header.
        header: u64,
        /// Nodes read.
        read: u64,
        /// Byte offset where the tree ended or where the count passed `header`.
        offset: u64,
    },
    /// The resolution is not positive and finite.
    BadResolution(f64),
}

impl fmt::Display for BtError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BtError::Io(e) => write!(f, ".bt i/o: {e}"),
            BtError::Read { offset, source } => {
                write!(f, ".bt read failed at byte {offset}: {source}")
            }
            BtError::NotAnOctomapFile(l) => {
                write!(f, "not an OctoMap .bt file: first line is {l:?}")
            }
            BtError::MissingField(k) => write!(f, ".bt header has no `{k}`"),
            BtError::BadField { field, value, line } => {
                write!(
                    f,
                    ".bt header line {line}: field `{field}` = {value:?} does not parse"
                )
            }
            BtError::HeaderTooLong { limit } => write!(
                f,
                ".bt header has no `data` line in its first {limit} bytes"
            ),
            BtError::UnsupportedTreeType(id) => {
                write!(f, ".bt tree type `{id}` is not supported (only OcTree)")
            }
            BtError::Truncated { offset } => {
                write!(f, ".bt data ends inside the tree at byte {offset}")
            }
            BtError::TooDeep { offset } => write!(
                f,
                ".bt inner node at byte {offset} is at depth 16, below which there is nothing"
            ),
            BtError::SizeMismatch {
                header,
                read,
                offset,
            } => {
                if read > header {
                    write!(
                        f,
                        ".bt header says {header} nodes, the data has more by byte {offset}"
                    )
                } else {
                    write!(
                        f,
                        ".bt header says {header} nodes, the data has {read} (tree ends at byte {offset})"
                    )
                }
            }
            BtError::BadResolution(r) => write!(f, ".bt resolution {r} is not positive"),
        }
    }
}

impl std::error::Error for BtError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            BtError::Io(e) | BtError::Read { source: e, .. } => Some(e),
            _ => None,
        }
    }
}

impl From<std::io::Error> for BtError {
    fn from(e: std::io::Error) -> Self {
        BtError::Io(e)
    }
}

/// Why a `.bt` file could not be read: the file and what was wrong in it.
#[derive(Debug)]
pub struct BtFileError {
    /// The file.
    pub path: std::path::PathBuf,
    /// What was wrong.
    pub error: BtError,
}

impl fmt::Display for BtFileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.path.display(), self.error)
    }
}

impl std::error::Error for BtFileError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&self.error)
    }
}

/// A child entry of the maximum-likelihood tree.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Node {
    Unknown,
    Free,
    Occupied,
    Inner,
}

impl Node {
    fn bits(self) -> u8 {
        match self {
            Node::Unknown => 0b00,
            Node::Free => 0b01,
            Node::Occupied => 0b10,
            Node::Inner => 0b11,
        }
    }
}

/// Morton code of a key: bit `b` of x, y, z at `3b`, `3b + 1`, `3b + 2`, so
/// that the child index at each depth is three consecutive bits.
fn morton(key: VoxelKey) -> u64 {
    let spread = |v: u16| {
        let mut x = u64::from(v);
        x = (x | (x << 16)) & 0x0000_FF00_00FF;
        x = (x | (x << 8)) & 0x00F0_0F00_F00F;
        x = (x | (x << 4)) & 0x0C30_C30C_30C3;
        (x | (x << 2)) & 0x2492_4924_9249
    };
    spread(key.0[0]) | (spread(key.0[1]) << 1) | (spread(key.0[2]) << 2)
}

/// A region of the map the writer walks: a dense block or a coarse leaf.
enum Region<'a> {
    Block(&'a LeafBlock),
    Coarse(f32),
}

struct Item<'a> {
    morton: u64,
    depth: u32,
    region: Region<'a>,
}

struct Writer<'a> {
    out: Vec<u8>,
    nodes: u64,
    model: &'a SensorModel,
}

impl Writer<'_> {
    fn state(&self, value: f32) -> Node {
        if value.is_nan() {
            Node::Unknown
        } else if self.model.is_occupied(value) {
            Node::Occupied
        } else {
            Node::Free
        }
    }

    /// Writes the node's two bytes after its children's kinds are known,
    /// or prunes it to a leaf when all eight are leaves of one state (or
    /// drops it when all eight are unknown).
    fn finish(&mut self, at: usize, kinds: [Node; 8]) -> Node {
        if kinds[0] != Node::Inner && kinds.iter().all(|&k| k == kinds[0]) {
            // The children were leaves or unknown: nothing of theirs was written.
            self.out.truncate(at);
            return kinds[0];
        }
        let mut bytes = [0u8; 2];
        for (i, k) in kinds.iter().enumerate() {
            bytes[i / 4] |= k.bits() << (2 * (i % 4));
            self.nodes += u64::from(*k != Node::Unknown);
        }
        self.out[at..at + 2].copy_from_slice(&bytes);
        Node::Inner
    }

    /// The node at `depth` over `items` (all inside it, sorted by Morton).
    fn node(&mut self, depth: u32, items: &[Item<'_>]) -> Node {
        match items {
            [] => return Node::Unknown,
            [one] if one.depth == depth => {
                return match one.region {
                    Region::Coarse(v) => self.state(v),
                    Region::Block(b) => self.block_node(b, depth, [0; 3]),
                };
            }
            _ => {}
        }
        let at = self.out.len();
        self.out.extend_from_slice(&[0, 0]);
        let shift = 3 * (TREE_DEPTH - 1 - depth);
        let mut kinds = [Node::Unknown; 8];
        let mut rest = items;
        for (c, kind) in kinds.iter_mut().enumerate() {
            let n = rest
                .iter()
                .take_while(|it| (it.morton >> shift) & 7 == c as u64)
                .count();
            *kind = self.node(depth + 1, &rest[..n]);
            rest = &rest[n..];
        }
        self.finish(at, kinds)
    }

    /// A node inside a dense block: `origin` is its lowest voxel within it.
    fn block_node(&mut self, b: &LeafBlock, depth: u32, origin: [u16; 3]) -> Node {
        if depth == TREE_DEPTH {
            return self.state(b.values[voxel_index(VoxelKey(origin))]);
        }
        let at = self.out.len();
        self.out.extend_from_slice(&[0, 0]);
        let half = 1u16 << (TREE_DEPTH - 1 - depth);
        let mut kinds = [Node::Unknown; 8];
        for (c, kind) in kinds.iter_mut().enumerate() {
            let o = [
                origin[0] + half * (c as u16 & 1),
                origin[1] + half * ((c as u16 >> 1) & 1),
                origin[2] + half * ((c as u16 >> 2) & 1),
            ];
            *kind = self.block_node(b, depth + 1, o);
        }
        self.finish(at, kinds)
    }
}

/// The tree data (after `data\n`) and its node count.
fn tree_data(map: &OccupancyMap) -> (Vec<u8>, u64) {
    let mut items: Vec<Item<'_>> = map
        .blocks()
        .map(|(bk, b)| Item {
            morton: morton(prefix_key(bk, BLOCK_DEPTH)),
            depth: BLOCK_DEPTH,
            region: Region::Block(b),
        })
        .chain(map.coarse_leaves().map(|(d, p, v)| Item {
            morton: morton(prefix_key(p, d)),
            depth: d,
            region: Region::Coarse(v),
        }))
        .collect();
    items.sort_unstable_by_key(|it| it.morton);
    let mut w = Writer {
        out: Vec::new(),
        nodes: 0,
        model: map.model(),
    };
    match w.node(0, &items) {
        Node::Unknown => (Vec::new(), 0),
        Node::Inner => (w.out, w.nodes + 1),
        leaf => {
            // The whole span is one state: the root keeps eight leaves.
            let b = leaf.bits();
            let byte = b | (b << 2) | (b << 4) | (b << 6);
            (vec![byte, byte], 9)
        }
    }
}

/// Writes `map` as a `.bt` stream.
pub fn write_bt(map: &OccupancyMap, mut out: impl Write) -> Result<(), BtError> {
    let (data, size) = tree_data(map);
    write!(
        out,
        "{BT_HEADER}\n# (feel free to add / change comments, but leave the first line as it is!)\n#\n\
         id OcTree\nsize {size}\nres {}\ndata\n",
        map.resolution()
    )?;
    out.write_all(&data)?;
    out.flush()?;
    Ok(())
}

/// Writes `map` to a `.bt` file.
pub fn save_bt(map: &OccupancyMap, path: &Path) -> Result<(), BtError> {
    let f = std::fs::File::create(path)?;
    write_bt(map, std::io::BufWriter::new(f))
}

/// A reader that counts the bytes taken from it, so that errors can name
/// the byte offset.
struct Counted<R> {
    inner: R,
    offset: u64,
}

impl<R: BufRead> Counted<R> {
    /// Reads one header line (without its `\n`) into `line`, never holding
    /// more than `budget` bytes; `Ok(false)` at end of stream.
    fn header_line(&mut self, line: &mut Vec<u8>, budget: &mut u64) -> Result<bool, BtError> {
        line.clear();
        loop {
            let offset = self.offset;
            let buf = self
                .inner
                .fill_buf()
                .map_err(|source| BtError::Read { offset, source })?;
            if buf.is_empty() {
                return Ok(!line.is_empty());
            }
            let (take, done) = match buf.iter().position(|&b| b == b'\n') {
                Some(i) => (i + 1, true),
                None => (buf.len(), false),
            };
            if take as u64 > *budget {
                return Err(BtError::HeaderTooLong {
                    limit: MAX_HEADER_BYTES,
                });
            }
            *budget -= take as u64;
            line.extend_from_slice(&buf[..take - usize::from(done)]);
            self.inner.consume(take);
            self.offset += take as u64;
            if done {
                return Ok(true);
            }
        }
    }
}

impl<R: Read> Read for Counted<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.offset += n as u64;
        Ok(n)
    }
}

/// Calls `leaf(depth, lowest key, occupied)` for every leaf of `.bt` tree
/// data in file order; returns the nodes read. Stops with an error as soon
/// as more than `max_nodes` nodes are seen, so a tree that goes on (or a
/// wrong header) costs no more than the header promised. Work is two bytes
/// read per inner node, the recursion at most 16 deep.
fn walk<R: Read>(
    data: &mut Counted<R>,
    max_nodes: u64,
    mut leaf: impl FnMut(u32, VoxelKey, bool),
) -> Result<u64, BtError> {
    fn node<R: Read>(
        data: &mut Counted<R>,
        depth: u32,
        origin: [u16; 3],
        leaf: &mut impl FnMut(u32, VoxelKey, bool),
        nodes: &mut u64,
        max_nodes: u64,
    ) -> Result<(), BtError> {
        let at = data.offset;
        if depth >= TREE_DEPTH {
            return Err(BtError::TooDeep { offset: at });
        }
        let mut bytes = [0u8; 2];
        data.read_exact(&mut bytes).map_err(|e| match e.kind() {
            std::io::ErrorKind::UnexpectedEof => BtError::Truncated {
                offset: data.offset,
            },
            _ => BtError::Read {
                offset: at,
                source: e,
            },
        })?;
        let half = 1u16 << (TREE_DEPTH - 1 - depth);
        let child_origin = |c: usize| {
            [
                origin[0] + half * (c as u16 & 1),
                origin[1] + half * ((c as u16 >> 1) & 1),
                origin[2] + half * ((c as u16 >> 2) & 1),
            ]
        };
        let bits = |c: usize| (bytes[c / 4] >> (2 * (c % 4))) & 0b11;
        for c in 0..8 {
            *nodes += u64::from(bits(c) != 0);
        }
        if *nodes > max_nodes {
            return Err(BtError::SizeMismatch {
                header: max_nodes,
                read: *nodes,
                offset: data.offset,
            });
        }
        for c in 0..8 {
            match bits(c) {
                0b01 => leaf(depth + 1, VoxelKey(child_origin(c)), false),
                0b10 => leaf(depth + 1, VoxelKey(child_origin(c)), true),
                _ => {}
            }
        }
        for c in 0..8 {
            if bits(c) == 0b11 {
                node(data, depth + 1, child_origin(c), leaf, nodes, max_nodes)?;
            }
        }
        Ok(())
    }
    let mut nodes = 1;
    node(data, 0, [0; 3], &mut leaf, &mut nodes, max_nodes)?;
    Ok(nodes)
}

/// The parsed text header of a `.bt` file.
#[derive(Clone, Debug, PartialEq)]
pub struct BtHeader {
    /// Tree type (`OcTree`).
    pub id: String,
    /// Node count.
    pub size: u64,
    /// Resolution, metres.
    pub resolution: f64,
}

/// Reads the header up to and including the `data` line (OctoMap's rules:
/// `#` lines are comments, unknown keys are skipped), at most
/// [`MAX_HEADER_BYTES`] of it.
pub fn read_header(input: &mut impl BufRead) -> Result<BtHeader, BtError> {
    let mut counted = Counted {
        inner: input,
        offset: 0,
    };
    read_header_counted(&mut counted)
}

fn read_header_counted<R: BufRead>(input: &mut Counted<R>) -> Result<BtHeader, BtError> {
    // The first line gets a small budget of its own: binary junk without a
    // newline is "not a .bt file", not "a long header".
    const FIRST_LINE_MAX: u64 = 4 * BT_HEADER.len() as u64;
    let mut first_budget = FIRST_LINE_MAX;
    let mut line = Vec::new();
    match input.header_line(&mut line, &mut first_budget) {
        Err(BtError::HeaderTooLong { .. }) => {
            return Err(BtError::NotAnOctomapFile(format!(
                "longer than {FIRST_LINE_MAX} bytes without a newline"
            )));
        }
        r => r?,
    };
    let mut budget = MAX_HEADER_BYTES - (FIRST_LINE_MAX - first_budget);
    if !line.starts_with(BT_HEADER.as_bytes()) {
        let shown: String = String::from_utf8_lossy(&line).chars().take(80).collect();
        return Err(BtError::NotAnOctomapFile(shown));
    }
    let (mut id, mut size, mut res) = (None, None, None);
    let mut number = 1;
    loop {
        if !input.header_line(&mut line, &mut budget)? {
            return Err(BtError::MissingField("data"));
        }
        number += 1;
        let text = String::from_utf8_lossy(&line);
        let mut words = text.split_whitespace();
        let (Some(key), value) = (words.next(), words.next()) else {
            continue;
        };
        let value = value.unwrap_or("").to_string();
        let bad = |field| BtError::BadField {
            field,
            value: value.clone(),
            line: number,
        };
        match key {
            "data" => break,
            "id" => id = Some(value),
            "size" => size = Some(value.parse::<u64>().map_err(|_| bad("size"))?),
            "res" => res = Some(value.parse::<f64>().map_err(|_| bad("res"))?),
            _ => {}
        }
    }
    let id = id.ok_or(BtError::MissingField("id"))?;
    if id != "OcTree" {
        return Err(BtError::UnsupportedTreeType(id));
    }
    Ok(BtHeader {
        id,
        size: size.ok_or(BtError::MissingField("size"))?,
        resolution: res.ok_or(BtError::MissingField("res"))?,
    })
}

/// Reads a `.bt` stream into a map using `model` (leaves take its clamping
/// bounds, as OctoMap's reader sets them).
///
/// This is the entry point for untrusted bytes (`read_bt(bytes, model)` with
/// `bytes: &[u8]`, e.g. a fuzzer's input): whatever the input, it returns an
/// error naming the byte offset rather than panic, hang or allocate more
/// than the input justifies. Time is linear in the bytes read; the header is
/// capped at [`MAX_HEADER_BYTES`]; the tree is read only up to the header's
/// `size` nodes; coarse leaves (depth 1 to 13) are stored as one entry each,
/// never expanded, and only leaves at depth 14 to 16 take dense blocks (at
/// most one 2 KiB block per inner node read).
pub fn read_bt(input: impl BufRead, model: SensorModel) -> Result<OccupancyMap, BtError> {
    let mut input = Counted {
        inner: input,
        offset: 0,
    };
    let header = read_header_counted(&mut input)?;
    let mut map = OccupancyMap::new(header.resolution, model)
        .map_err(|_| BtError::BadResolution(header.resolution))?;
    if header.size == 0 {
        return Ok(map);
    }
    let (lo, hi) = (model.clamp_min, model.clamp_max);
    let nodes = walk(&mut input, header.size, |depth, key, occupied| {
        map.set_leaf(Leaf {
            key,
            depth,
            value: if occupied { hi } else { lo },
        })
    })?;
    if nodes != header.size {
        return Err(BtError::SizeMismatch {
            header: header.size,
            read: nodes,
            offset: input.offset,
        });
    }
    Ok(map)
}

/// Reads a `.bt` file; errors name the file.
pub fn load_bt(path: &Path, model: SensorModel) -> Result<OccupancyMap, BtFileError> {
    let named = |error| BtFileError {
        path: path.to_path_buf(),
        error,
    };
    let f = std::fs::File::open(path).map_err(|e| {
        named(BtError::Read {
            offset: 0,
            source: e,
        })
    })?;
    read_bt(std::io::BufReader::new(f), model).map_err(named)
}

/// The leaves of the tree the `.bt` writer produces (maximum likelihood,
/// pruned by state) as `(depth, lowest key, occupied)`, in file order: what
/// any OctoMap reader sees as the leaves of our map.
pub fn written_leaves(map: &OccupancyMap) -> Vec<(u32, VoxelKey, bool)> {
    let (data, size) = tree_data(map);
    let mut leaves = Vec::new();
    if size > 0 {
        // Our own data: it walks without error.
        let mut data = Counted {
            inner: data.as_slice(),
            offset: 0,
        };
        let _ = walk(&mut data, size, |d, k, o| leaves.push((d, k, o)));
    }
    leaves
}

// A dense block is exactly one octree node with all its descendants.
const _: () = assert!(BLOCK_BITS + BLOCK_DEPTH == TREE_DEPTH);

#[cfg(test)]
mod tests {
    use super::*;

    fn map() -> OccupancyMap {
        OccupancyMap::new(0.1, SensorModel::default()).unwrap()
    }

    fn leaf_set(m: &OccupancyMap) -> Vec<(VoxelKey, bool)> {
        let mut v: Vec<(VoxelKey, bool)> = m
            .leaves()
            .flat_map(|l| {
                let e = l.edge_voxels() as u16;
                let occ = m.model().is_occupied(l.value);
                (0..e).flat_map(move |z| {
                    (0..e).flat_map(move |y| {
                        (0..e).map(move |x| {
                            (
                                VoxelKey([l.key.0[0] + x, l.key.0[1] + y, l.key.0[2] + z]),
                                occ,
                            )
                        })
                    })
                })
            })
            .collect();
        v.sort_unstable();
        v
    }

    #[test]
    fn one_voxel_file_matches_octomap_byte_for_byte() {
        // OctoMap 1.9.7: updateNode((0.05, 0.05, 0.05), true) + writeBinary.
        let mut m = map();
        m.update_voxel(m.converter().key([0.05; 3]).unwrap(), true);
        let mut out = Vec::new();
        write_bt(&m, &mut out).unwrap();
        let text = String::from_utf8_lossy(&out[..out.len() - 32]).to_string();
        assert!(
            text.starts_with(
            "# Octomap OcTree binary file\n# (feel free to add / change comments, but leave the first line as it is!)\n#\nid OcTree\nsize 17\nres 0.1\ndata\n"
            ),
            "{text:?}"
        );
        let data = &out[out.len() - 32..];
        let mut want = vec![0x00, 0xC0];
        for _ in 0..14 {
            want.extend_from_slice(&[0x03, 0x00]);
        }
        want.extend_from_slice(&[0x02, 0x00]);
        assert_eq!(data, &want[..]);
    }

    #[test]
    fn round_trip_keeps_every_voxel_state_and_pruning() {
        let mut m = map();
        let pts: Vec<[f32; 3]> = (0..600)
            .map(|i| {
                let a = i as f32 * 0.0105;
                [2.0 * a.cos(), 2.0 * a.sin(), -0.4 + 0.1 * (i % 9) as f32]
            })
            .collect();
        m.insert_point_cloud([0.0, 0.0, 0.0], &pts, Some(1.8));
        m.insert_point_cloud([0.2, 0.1, 0.0], &pts, None);
        let mut bytes = Vec::new();
        write_bt(&m, &mut bytes).unwrap();
        let back = read_bt(bytes.as_slice(), SensorModel::default()).unwrap();
        assert_eq!(leaf_set(&back), leaf_set(&m));
        // The re-read map writes the same file.
        let mut again = Vec::new();
        write_bt(&back, &mut again).unwrap();
        assert_eq!(again, bytes);
        // Leaves of the written tree: no eight siblings share a state.
        let leaves = written_leaves(&m);
        assert!(
            leaves.iter().any(|l| l.0 < TREE_DEPTH),
            "some leaves pruned"
        );
    }

    #[test]
    fn corrupt_files_are_rejected_with_a_reason() {
        let mut m = map();
        m.update_voxel(VoxelKey([1, 2, 3]), false);
        let mut bytes = Vec::new();
        write_bt(&m, &mut bytes).unwrap();
        let model = SensorModel::default();
        let cut = &bytes[..bytes.len() - 1];
        assert!(matches!(
            read_bt(cut, model),
            Err(BtError::Truncated { .. })
        ));
        let text = String::from_utf8_lossy(&bytes).replace("size 17", "size 18");
        // The data bytes are not all UTF-8: rebuild from the original.
        let hdr_end = bytes.windows(5).position(|w| w == b"data\n").unwrap() + 5;
        let mut wrong = text.as_bytes()[..text.find("data\n").unwrap() + 5].to_vec();
        wrong.extend_from_slice(&bytes[hdr_end..]);
        let r = read_bt(wrong.as_slice(), model);
        assert!(
            matches!(
                r,
                Err(BtError::SizeMismatch {
                    header: 18,
                    read: 17,
                    ..
                })
            ),
            "{r:?}"
        );
        assert!(matches!(
            read_bt(&b"hello\n"[..], model),
            Err(BtError::NotAnOctomapFile(_))
        ));
        let color = b"# Octomap OcTree binary file\nid ColorOcTree\nsize 0\nres 0.1\ndata\n";
        assert!(matches!(
            read_bt(&color[..], model),
            Err(BtError::UnsupportedTreeType(_))
        ));
        let empty = b"# Octomap OcTree binary file\nid OcTree\nsize 0\nres 0.1\ndata\n";
        assert_eq!(read_bt(&empty[..], model).unwrap().stats().known_voxels, 0);
    }

    /// The header of the 61-byte reproducer, before its tree bytes.
    const HEADER_SIZE_2: &[u8] =
        b"# Octomap OcTree binary file\nid OcTree\nsize 2\nres 0.1\ndata\n";

    fn with_data(header: &[u8], data: &[u8]) -> Vec<u8> {
        let mut v = header.to_vec();
        v.extend_from_slice(data);
        v
    }

    #[test]
    fn a_coarse_leaf_at_depth_1_reads_as_one_leaf_not_its_voxels() {
        // The reproducer: root with child 0 an occupied leaf (bits 10).
        let bytes = with_data(HEADER_SIZE_2, &[0x02, 0x00]);
        assert_eq!(bytes.len(), 61);
        let m = read_bt(bytes.as_slice(), SensorModel::default()).unwrap();
        let s = m.stats();
        assert_eq!(s.coarse_leaves, 1);
        assert_eq!(s.blocks, 0, "no voxel was expanded");
        // One depth-1 leaf is 2^15 voxels per edge.
        assert_eq!(s.occupied_voxels, 1u64 << 45);
        assert!(s.memory_bytes < 1 << 20, "{s:?}");
        assert_eq!(m.occupied(VoxelKey([0, 0, 0])), Some(true));
        assert_eq!(m.occupied(VoxelKey([32767, 32767, 32767])), Some(true));
        assert_eq!(m.occupied(VoxelKey([32768, 0, 0])), None);
        // Every depth from 1 to 13 is one coarse leaf; 14 to 16 fill one block.
        for depth in 1..=16u32 {
            let mut data = Vec::new();
            for _ in 1..depth {
                data.extend_from_slice(&[0x03, 0x00]);
            }
            data.extend_from_slice(&[0x02, 0x00]);
            let header = format!(
                "# Octomap OcTree binary file\nid OcTree\nsize {}\nres 0.1\ndata\n",
                depth + 1
            );
            let m = read_bt(
                with_data(header.as_bytes(), &data).as_slice(),
                SensorModel::default(),
            )
            .unwrap_or_else(|e| panic!("depth {depth}: {e}"));
            let s = m.stats();
            assert_eq!(
                s.occupied_voxels,
                1u64 << (3 * (16 - depth)),
                "depth {depth}"
            );
            assert_eq!(s.blocks, usize::from(depth > 13), "depth {depth}");
        }
    }

    #[test]
    fn hostile_trees_fail_at_a_named_byte_offset_without_reading_on() {
        let model = SensorModel::default();
        let header_len = HEADER_SIZE_2.len() as u64;
        // Truncated: one byte of the root's two.
        let r = read_bt(with_data(HEADER_SIZE_2, &[0x02]).as_slice(), model);
        match r {
            Err(BtError::Truncated { offset }) => assert_eq!(offset, header_len + 1),
            other => panic!("{other:?}"),
        }
        // A size line claiming far more nodes than the file holds: the tree
        // ends, and the error says where.
        let huge =
            b"# Octomap OcTree binary file\nid OcTree\nsize 18446744073709551615\nres 0.1\ndata\n";
        match read_bt(with_data(huge, &[0x02, 0x00]).as_slice(), model) {
            Err(e @ BtError::SizeMismatch { read: 2, .. }) => {
                assert!(
                    e.to_string().contains(&format!("byte {}", huge.len() + 2)),
                    "{e}"
                )
            }
            other => panic!("{other:?}"),
        }
        // A size line claiming fewer: reading stops once the count passes it.
        let deep = vec![0xFF; 1 << 20];
        match read_bt(with_data(HEADER_SIZE_2, &deep).as_slice(), model) {
            Err(BtError::SizeMismatch {
                header: 2,
                read: 9,
                offset,
            }) => {
                assert_eq!(offset, header_len + 2)
            }
            other => panic!("{other:?}"),
        }
        // Nesting past depth 16: every node inner, child 0 only.
        let big = b"# Octomap OcTree binary file\nid OcTree\nsize 1000\nres 0.1\ndata\n";
        let chain = [0x03, 0x00].repeat(40);
        match read_bt(with_data(big, &chain).as_slice(), model) {
            Err(e @ BtError::TooDeep { offset }) => {
                assert_eq!(offset, big.len() as u64 + 32, "16 inner nodes of 2 bytes");
                assert!(e.to_string().contains(&format!("byte {offset}")), "{e}");
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_header_without_end_is_refused_after_a_bounded_read() {
        let model = SensorModel::default();
        // No newline at all (as /dev/zero): stops at the header cap.
        let zeros = std::io::repeat(0).take(16 * MAX_HEADER_BYTES);
        let r = read_bt(std::io::BufReader::new(zeros), model);
        assert!(matches!(r, Err(BtError::NotAnOctomapFile(_))), "{r:?}");
        // A right first line, then comments for ever.
        let mut endless = format!("{BT_HEADER}\n").into_bytes();
        endless.extend(b"# comment\n".repeat(10_000));
        let r = read_bt(endless.as_slice(), model);
        assert!(
            matches!(
                r,
                Err(BtError::HeaderTooLong {
                    limit: MAX_HEADER_BYTES
                })
            ),
            "{r:?}"
        );
        // An infinite first line is refused without buffering it.
        let r = read_bt(std::io::BufReader::new(std::io::repeat(b'#')), model);
        assert!(matches!(r, Err(BtError::NotAnOctomapFile(_))), "{r:?}");
        // A bad field names its line.
        let bad = b"# Octomap OcTree binary file\nid OcTree\nsize lots\nres 0.1\ndata\n";
        let e = read_bt(&bad[..], model).unwrap_err();
        assert!(
            e.to_string().contains("line 3") && e.to_string().contains("lots"),
            "{e}"
        );
    }

    #[test]
    fn load_bt_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("cut.bt");
        std::fs::write(&p, with_data(HEADER_SIZE_2, &[0x02])).unwrap();
        let e = load_bt(&p, SensorModel::default()).unwrap_err();
        let text = e.to_string();
        assert!(
            text.contains("cut.bt") && text.contains("byte 60"),
            "{text}"
        );
        assert!(std::error::Error::source(&e).is_some());
        let e = load_bt(&dir.path().join("missing.bt"), SensorModel::default()).unwrap_err();
        assert!(e.to_string().contains("missing.bt"), "{e}");
    }

    #[test]
    fn memory_read_is_bounded_by_the_bytes_of_the_file() {
        // The worst case of the dense layout: 512 depth-13 nodes, each with
        // one occupied voxel leaf below, so every 2 bytes of them cost a block.
        fn subtree(depth: u32, out: &mut Vec<u8>, nodes: &mut u64) {
            match depth {
                0..=9 => {
                    out.extend_from_slice(&[0x03, 0x00]);
                    *nodes += 1;
                    subtree(depth + 1, out, nodes);
                }
                10..=12 => {
                    out.extend_from_slice(&[0xFF, 0xFF]);
                    *nodes += 8;
                    for _ in 0..8 {
                        subtree(depth + 1, out, nodes);
                    }
                }
                _ => {
                    // Depth 13: child 0 an occupied leaf at depth 14.
                    out.extend_from_slice(&[0x02, 0x00]);
                    *nodes += 1;
                }
            }
        }
        let (mut data, mut nodes) = (Vec::new(), 1);
        subtree(0, &mut data, &mut nodes);
        let header = format!("{BT_HEADER}\nid OcTree\nsize {nodes}\nres 0.1\ndata\n");
        let bytes = with_data(header.as_bytes(), &data);
        let m = read_bt(bytes.as_slice(), SensorModel::default()).unwrap();
        let s = m.stats();
        assert_eq!(s.blocks, 512);
        assert_eq!(s.occupied_voxels, 512 * 64, "a depth-14 leaf is 4^3 voxels");
        // At most one block (2 KiB of values, plus its key and table slot,
        // with the tables' growth slack) per 2-byte inner node read.
        let per_byte = s.memory_bytes as f64 / bytes.len() as f64;
        assert!(
            per_byte < 4096.0,
            "{per_byte} bytes of map per byte of file"
        );
    }
}
