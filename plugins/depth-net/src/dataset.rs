//! Training data: ColoRadar-layout sequences read with the coloradar reader,
//! each radar frame paired with its label, the nearest LiDAR scan moved into
//! the cascade frame and projected with `lidar-depth`'s projection (empty
//! pixel = 10 m, in-range mask = depth below the last range bin centre).
//!
//! Labels are made once when a sequence is opened (they are small); the
//! heat volumes are read from disk per batch (1-2 MB each, page-cached).

use crate::error::DatasetError;
use crate::normalisation::InputNorm;
use crate::volume::network_input;
use radarflow_kinds::coloradar::{Sequence, nearest};
use radarflow_kinds::lidar::project;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// Depth of label pixels without a LiDAR point, metres (the published code's).
pub const EMPTY_DEPTH: f32 = 10.0;

/// The elevation rows the network sees (REFERENCE.md §4: bins 8..24 of 32).
pub const ELEVATION_ROWS: Range<usize> = 8..24;

/// One radar frame with its label.
pub struct Frame {
    /// Index into [`Dataset::sequences`].
    pub sequence: usize,
    /// Radar frame number in its sequence.
    pub index: usize,
    /// LiDAR depth, `[elev][azim]`, metres.
    pub depth: Vec<f32>,
    /// 1 where the label is in range.
    pub mask: Vec<u8>,
}

/// A set of sequences and their labelled frames.
pub struct Dataset {
    /// The sequences, in the order given.
    pub sequences: Vec<Sequence>,
    /// Every frame of every sequence.
    pub frames: Vec<Frame>,
    /// Elevation rows read from each heatmap.
    pub elevation_rows: Range<usize>,
    /// Azimuth bin centres, radians.
    pub azimuth: Vec<f32>,
    /// Elevation bin centres of the rows read, radians.
    pub elevation: Vec<f32>,
    /// Range bin centres, metres.
    pub range: Vec<f32>,
}

/// The sequence folders in `dir`: `dir` itself when it holds
/// `cascade/heatmaps`, else its sub-folders that do, in name order.
pub fn find_sequences(dir: &Path) -> Result<Vec<PathBuf>, DatasetError> {
    let is_seq = |p: &Path| p.join("cascade").join("heatmaps").is_dir();
    if is_seq(dir) {
        return Ok(vec![dir.to_path_buf()]);
    }
    let mut found: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|_| DatasetError::NoSequence(dir.to_path_buf()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| is_seq(p))
        .collect();
    found.sort();
    if found.is_empty() {
        return Err(DatasetError::NoSequence(dir.to_path_buf()));
    }
    Ok(found)
}

impl Dataset {
    /// Opens every sequence in or below `dirs` (see [`find_sequences`]),
    /// keeping at most `max_frames` frames of each (0: all), evenly spaced.
    pub fn open(dirs: &[PathBuf], max_frames: usize) -> Result<Dataset, DatasetError> {
        let mut ds = Dataset {
            sequences: Vec::new(),
            frames: Vec::new(),
            elevation_rows: ELEVATION_ROWS,
            azimuth: Vec::new(),
            elevation: Vec::new(),
            range: Vec::new(),
        };
        for dir in dirs {
            for path in find_sequences(dir)? {
                ds.add(&path, max_frames)?;
            }
        }
        if ds.frames.is_empty() {
            return Err(DatasetError::Empty);
        }
        Ok(ds)
    }

    fn add(&mut self, path: &Path, max_frames: usize) -> Result<(), DatasetError> {
        let seq = Sequence::open(path, None)?;
        let h = &seq.calib.heatmap;
        if h.num_elevation_bins < self.elevation_rows.end {
            return Err(DatasetError::Mismatch {
                path: path.to_path_buf(),
                message: format!(
                    "{} elevation bins, the network reads rows {:?}",
                    h.num_elevation_bins, self.elevation_rows
                ),
            });
        }
        let azimuth: Vec<f32> = h.azimuth_bins.iter().map(|&x| x as f32).collect();
        let elevation: Vec<f32> = h.elevation_bins[self.elevation_rows.clone()]
            .iter()
            .map(|&x| x as f32)
            .collect();
        let range: Vec<f32> = h.ranges().iter().map(|&x| x as f32).collect();
        if self.sequences.is_empty() {
            (self.azimuth, self.elevation, self.range) = (azimuth, elevation, range);
        } else if (&azimuth, &elevation, &range) != (&self.azimuth, &self.elevation, &self.range) {
            return Err(DatasetError::Mismatch {
                path: path.to_path_buf(),
                message: "its bin centres differ from the first sequence's".into(),
            });
        }
        let n = seq.frames();
        let take = if max_frames == 0 {
            n
        } else {
            max_frames.min(n)
        };
        let tf = seq.cascade_from_lidar();
        let (ne, na) = (self.elevation.len(), self.azimuth.len());
        let r_max = *self.range.last().unwrap_or(&0.0);
        let id = self.sequences.len();
        for k in 0..take {
            let index = k * n / take;
            let mut depth = vec![0f32; ne * na];
            let mut mask = vec![0u8; ne * na];
            let scan = match nearest(&seq.lidar_stamps, seq.radar_stamps[index]) {
                Some(i) => seq.read_lidar(i)?,
                None => Vec::new(),
            };
            let points = scan.iter().map(|p| {
                let q = tf.apply([f64::from(p[0]), f64::from(p[1]), f64::from(p[2])]);
                [q[0] as f32, q[1] as f32, q[2] as f32, p[3]]
            });
            project(
                points,
                &self.azimuth,
                &self.elevation,
                r_max,
                EMPTY_DEPTH,
                &mut depth,
                &mut mask,
            );
            self.frames.push(Frame {
                sequence: id,
                index,
                depth,
                mask,
            });
        }
        self.sequences.push(seq);
        Ok(())
    }

    /// (elevation, azimuth, range) bins of the network input.
    pub fn dims(&self) -> (usize, usize, usize) {
        (self.elevation.len(), self.azimuth.len(), self.range.len())
    }

    /// Reads frame `i`'s heat rows into `heat` (resized).
    pub fn read_heat(&self, i: usize, heat: &mut Vec<f32>) -> Result<(), DatasetError> {
        let f = &self.frames[i];
        let (ne, na, nr) = self.dims();
        heat.resize(ne * na * nr * 2, 0.0);
        self.sequences[f.sequence].read_heatmap_into(f.index, self.elevation_rows.clone(), heat)?;
        Ok(())
    }

    /// Frame `i`'s normalised network input for azimuth columns `azim`, as
    /// `[range][elev][azim]` in `out`; `heat` is scratch.
    pub fn input(
        &self,
        i: usize,
        azim: Range<usize>,
        norm: &InputNorm,
        heat: &mut Vec<f32>,
        out: &mut Vec<f32>,
    ) -> Result<(), DatasetError> {
        self.read_heat(i, heat)?;
        network_input(heat, self.dims(), azim, norm, out);
        Ok(())
    }

    /// The normalisation measured on up to `max` evenly spaced frames.
    pub fn measure_norm(&self, max: usize) -> Result<InputNorm, DatasetError> {
        let n = self.frames.len();
        let take = max.clamp(1, n);
        let mut vols = Vec::with_capacity(take);
        for k in 0..take {
            let mut heat = Vec::new();
            self.read_heat(k * n / take, &mut heat)?;
            vols.push(heat);
        }
        Ok(InputNorm::measure(vols.iter().map(Vec::as_slice)))
    }
}
