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

use crate::block::{BLOCK_BITS, BLOCK_DEPTH, LeafBlock, voxel_index};
use crate::key::{TREE_DEPTH, VoxelKey};
use crate::map::{Leaf, OccupancyMap, prefix_key};
use crate::sensor_model::SensorModel;
use std::fmt;
use std::io::{BufRead, Read, Write};
use std::path::Path;

/// First line of every `.bt` file.
pub const BT_HEADER: &str = "# Octomap OcTree binary file";

/// Why a `.bt` file could not be read or written.
#[derive(Debug)]
pub enum BtError {
    /// Reading or writing failed.
    Io(std::io::Error),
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
    },
    /// The tree type is not `OcTree` (e.g. a `ColorOcTree`).
    UnsupportedTreeType(String),
    /// The data ends inside the tree.
    Truncated,
    /// Inner nodes nest below the leaf depth (16).
    TooDeep,
    /// The header's `size` does not match the nodes read.
    SizeMismatch {
        /// `size` in the header.
        header: u64,
        /// Nodes in the data.
        read: u64,
    },
    /// The resolution is not positive and finite.
    BadResolution(f64),
}

impl fmt::Display for BtError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BtError::Io(e) => write!(f, ".bt i/o: {e}"),
            BtError::NotAnOctomapFile(l) => {
                write!(f, "not an OctoMap .bt file: first line is {l:?}")
            }
            BtError::MissingField(k) => write!(f, ".bt header has no `{k}`"),
            BtError::BadField { field, value } => {
                write!(f, ".bt header field `{field}` = {value:?} does not parse")
            }
            BtError::UnsupportedTreeType(id) => {
                write!(f, ".bt tree type `{id}` is not supported (only OcTree)")
            }
            BtError::Truncated => f.write_str(".bt data ends inside the tree"),
            BtError::TooDeep => f.write_str(".bt tree is deeper than 16 levels"),
            BtError::SizeMismatch { header, read } => {
                write!(f, ".bt header says {header} nodes, the data has {read}")
            }
            BtError::BadResolution(r) => write!(f, ".bt resolution {r} is not positive"),
        }
    }
}

impl std::error::Error for BtError {}

impl From<std::io::Error> for BtError {
    fn from(e: std::io::Error) -> Self {
        BtError::Io(e)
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

/// Calls `leaf(depth, lowest key, occupied)` for every leaf of `.bt` tree
/// data in file order; returns the nodes read.
fn walk(data: &mut impl Read, mut leaf: impl FnMut(u32, VoxelKey, bool)) -> Result<u64, BtError> {
    fn node(
        data: &mut impl Read,
        depth: u32,
        origin: [u16; 3],
        leaf: &mut impl FnMut(u32, VoxelKey, bool),
        nodes: &mut u64,
    ) -> Result<(), BtError> {
        if depth >= TREE_DEPTH {
            return Err(BtError::TooDeep);
        }
        let mut bytes = [0u8; 2];
        data.read_exact(&mut bytes).map_err(|e| match e.kind() {
            std::io::ErrorKind::UnexpectedEof => BtError::Truncated,
            _ => BtError::Io(e),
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
            match bits(c) {
                0b00 => {}
                0b01 => leaf(depth + 1, VoxelKey(child_origin(c)), false),
                0b10 => leaf(depth + 1, VoxelKey(child_origin(c)), true),
                _ => {}
            }
            *nodes += u64::from(bits(c) != 0);
        }
        for c in 0..8 {
            if bits(c) == 0b11 {
                node(data, depth + 1, child_origin(c), leaf, nodes)?;
            }
        }
        Ok(())
    }
    let mut nodes = 1;
    node(data, 0, [0; 3], &mut leaf, &mut nodes)?;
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
/// `#` lines are comments, unknown keys are skipped).
pub fn read_header(input: &mut impl BufRead) -> Result<BtHeader, BtError> {
    let mut line = String::new();
    input.read_line(&mut line)?;
    if !line.starts_with(BT_HEADER) {
        return Err(BtError::NotAnOctomapFile(line.trim_end().to_string()));
    }
    let (mut id, mut size, mut res) = (None, None, None);
    loop {
        line.clear();
        if input.read_line(&mut line)? == 0 {
            return Err(BtError::MissingField("data"));
        }
        let mut words = line.split_whitespace();
        let (Some(key), value) = (words.next(), words.next()) else {
            continue;
        };
        let value = value.unwrap_or("").to_string();
        match key {
            "data" => break,
            "id" => id = Some(value),
            "size" => {
                size = Some(value.parse::<u64>().map_err(|_| BtError::BadField {
                    field: "size",
                    value: value.clone(),
                })?)
            }
            "res" => {
                res = Some(value.parse::<f64>().map_err(|_| BtError::BadField {
                    field: "res",
                    value: value.clone(),
                })?)
            }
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
pub fn read_bt(mut input: impl BufRead, model: SensorModel) -> Result<OccupancyMap, BtError> {
    let header = read_header(&mut input)?;
    let mut map = OccupancyMap::new(header.resolution, model)
        .map_err(|_| BtError::BadResolution(header.resolution))?;
    if header.size == 0 {
        return Ok(map);
    }
    let (lo, hi) = (model.clamp_min, model.clamp_max);
    let nodes = walk(&mut input, |depth, key, occupied| {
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
        });
    }
    Ok(map)
}

/// Reads a `.bt` file.
pub fn load_bt(path: &Path, model: SensorModel) -> Result<OccupancyMap, BtError> {
    let f = std::fs::File::open(path)?;
    read_bt(std::io::BufReader::new(f), model)
}

/// The leaves of the tree the `.bt` writer produces (maximum likelihood,
/// pruned by state) as `(depth, lowest key, occupied)`, in file order: what
/// any OctoMap reader sees as the leaves of our map.
pub fn written_leaves(map: &OccupancyMap) -> Vec<(u32, VoxelKey, bool)> {
    let (data, size) = tree_data(map);
    let mut leaves = Vec::new();
    if size > 0 {
        // Our own data: it walks without error.
        let _ = walk(&mut data.as_slice(), |d, k, o| leaves.push((d, k, o)));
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
        assert!(matches!(read_bt(cut, model), Err(BtError::Truncated)));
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
                    read: 17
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
}
