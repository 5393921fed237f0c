//! The training data on disk: one safetensors file per split (readable from Python with the
//! `safetensors` package, or by any tool that reads its 8-byte-length + JSON header + raw data
//! layout) and a manifest.json beside them.
//!
//! Tensors of a split (N steps, T trials, H x W grid):
//!   maps          U8  [N, H, W/8] occupancy map of each step, bit-packed along rows, most
//!                                 significant bit first (numpy.unpackbits(maps, axis=2))
//!   states        F32 [N, 7]      robot x, y, vx, vy, goal x, goal y, heading
//!   step_trial    I64 [N]         index of the step's trial (row of `free` and `trial_seeds`)
//!   truth_offsets I64 [N + 1]     V_t of step n is truth_points[truth_offsets[n]..truth_offsets[n+1]]
//!   truth_points  F32 [P, 2]      ground-truth footprint samples V_t, all steps back to back
//!   truth_obstacle U8 [P]         the scene obstacle each sample lies on (255: unknown; files
//!                                 written before it existed read back as all unknown)
//!   heights       U8  [M]         the byte of each occupied cell (shared_types::heights: 1 + the
//!                                 tallest return in cm), step by step in cell order
//!   height_offsets I64 [N + 1]    step n's are heights[height_offsets[n]..height_offsets[n+1]]
//!                                 (files written before heights have neither and read as 1)
//!   seen          U8  [N, H, W/8] the floor the camera had seen free in the step's trial up to it
//!                                 (crate::seen), packed alike (files written before it have none)
//!   free          U8  [T, H, W/8] Omega_neg of each trial's scene (1 = certainly free), packed alike
//!   trial_seeds   I64 [T]         scene seed of each trial

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_json::json;

/// One split in memory.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Split {
    pub height: usize,
    /// A multiple of 8.
    pub width: usize,
    /// Bit-packed maps, `cells() / 8` bytes each.
    pub maps: Vec<u8>,
    pub states: Vec<[f32; 7]>,
    pub step_trial: Vec<i64>,
    pub truth_offsets: Vec<i64>,
    pub truth_points: Vec<[f32; 2]>,
    /// Obstacle index of each truth point (`UNKNOWN_OBSTACLE` where not recorded).
    pub truth_obstacle: Vec<u8>,
    /// The height codes of each step's occupied cells in cell order, and where each step's
    /// begin (`height_offsets` empty: a file without heights, every occupied cell reads 1).
    pub heights: Vec<u8>,
    pub height_offsets: Vec<i64>,
    /// Bit-packed seen-free floor of each step (crate::seen), None for data recorded without.
    pub seen: Option<Vec<u8>>,
    /// Bit-packed free cells, one map per trial.
    pub free: Vec<u8>,
    pub trial_seeds: Vec<i64>,
}

/// 0/1 bytes to bits, most significant first.
pub fn pack(cells: &[u8], out: &mut Vec<u8>) {
    for chunk in cells.chunks(8) {
        out.push(chunk.iter().enumerate().fold(0u8, |b, (i, &c)| b | (u8::from(c != 0) << (7 - i))));
    }
}

/// Bits back to 0/1 bytes.
pub fn unpack(bits: &[u8], out: &mut [u8]) {
    for (i, c) in out.iter_mut().enumerate() {
        *c = (bits[i / 8] >> (7 - i % 8)) & 1;
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub format: String,
    pub scenario: String,
    pub grid_cells: u32,
    pub config_hash: String,
    /// Split name to (first seed, trials, steps).
    pub splits: BTreeMap<String, SplitInfo>,
    pub controller: String,
    /// The perception settings that shaped the recorded maps (manifests without them had the
    /// defaults).
    #[serde(default)]
    pub maps: shared_types::config::MapSettings,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SplitInfo {
    pub seeds: [u64; 2],
    pub trials: usize,
    pub steps: usize,
    pub truth_points: usize,
}

pub const FORMAT: &str = "gmipc-dataset-1";

/// `truth_obstacle` of a sample whose obstacle was not recorded.
pub const UNKNOWN_OBSTACLE: u8 = u8::MAX;

/// A robot state as the `states` tensor stores it: x, y, vx, vy, goal x, goal y, heading.
pub fn state_vector(r: &shared_types::RobotState) -> [f32; 7] {
    [r.position[0], r.position[1], r.velocity[0], r.velocity[1], r.goal[0], r.goal[1], r.heading]
}

impl Split {
    pub fn new(height: usize, width: usize) -> Self {
        Self { height, width, truth_offsets: vec![0], height_offsets: vec![0], ..Default::default() }
    }

    pub fn steps(&self) -> usize {
        self.states.len()
    }

    pub fn trials(&self) -> usize {
        self.trial_seeds.len()
    }

    pub fn cells(&self) -> usize {
        self.height * self.width
    }

    fn packed(&self) -> usize {
        self.cells() / 8
    }

    /// Whether the maps carry heights (files from before session 18 do not).
    pub fn has_heights(&self) -> bool {
        !self.height_offsets.is_empty()
    }

    /// The map of step `n` as the occupancy service sent it, unpacked into `out` (cells()
    /// bytes): 0 free, else the cell's height code (1 without heights).
    pub fn map(&self, n: usize, out: &mut [u8]) {
        unpack(&self.maps[n * self.packed()..(n + 1) * self.packed()], out);
        if self.has_heights() {
            let codes = &self.heights[self.height_offsets[n] as usize..self.height_offsets[n + 1] as usize];
            for (c, &h) in out.iter_mut().filter(|c| **c != 0).zip(codes) {
                *c = h;
            }
        }
    }

    pub fn truth(&self, n: usize) -> &[[f32; 2]] {
        &self.truth_points[self.truth_offsets[n] as usize..self.truth_offsets[n + 1] as usize]
    }

    /// The obstacle of each of `truth(n)`'s samples.
    pub fn truth_obstacles(&self, n: usize) -> &[u8] {
        &self.truth_obstacle[self.truth_offsets[n] as usize..self.truth_offsets[n + 1] as usize]
    }

    /// Whether each step carries the floor seen free (data from session 25 on).
    pub fn has_seen(&self) -> bool {
        self.seen.is_some()
    }

    /// Records the seen floor with every step from now on (before the first step).
    pub fn record_seen(&mut self) {
        if self.steps() == 0 {
            self.seen = Some(Vec::new());
        }
    }

    /// The seen floor of the step pushed last (one byte per cell, 1 = seen free).
    pub fn push_seen(&mut self, seen: &[u8]) {
        if let Some(s) = &mut self.seen {
            pack(seen, s);
        }
    }

    /// The seen-free floor of step `n`, unpacked into `out`; all 0 for data without it.
    pub fn seen_of(&self, n: usize, out: &mut [u8]) {
        match &self.seen {
            Some(s) => unpack(&s[n * self.packed()..(n + 1) * self.packed()], out),
            None => out.fill(0),
        }
    }

    /// The free cells of step `n`'s trial, unpacked into `out`.
    pub fn free_of(&self, n: usize, out: &mut [u8]) {
        let t = self.step_trial[n] as usize;
        unpack(&self.free[t * self.packed()..(t + 1) * self.packed()], out)
    }

    /// Appends a trial's free cells; returns its index.
    pub fn push_trial(&mut self, seed: u64, free: &[u8]) -> i64 {
        pack(free, &mut self.free);
        self.trial_seeds.push(seed as i64);
        self.trial_seeds.len() as i64 - 1
    }

    pub fn push_step(
        &mut self,
        trial: i64,
        map: &[u8],
        state: [f32; 7],
        truth: impl IntoIterator<Item = [f32; 2]>,
    ) {
        self.push_labelled_step(trial, map, state, truth.into_iter().map(|p| (p, UNKNOWN_OBSTACLE)));
    }

    /// `push_step` with the obstacle index of each truth point.
    pub fn push_labelled_step(
        &mut self,
        trial: i64,
        map: &[u8],
        state: [f32; 7],
        truth: impl IntoIterator<Item = ([f32; 2], u8)>,
    ) {
        pack(map, &mut self.maps);
        if self.has_heights() {
            self.heights.extend(map.iter().filter(|&&c| c != 0));
            self.height_offsets.push(self.heights.len() as i64);
        }
        self.states.push(state);
        self.step_trial.push(trial);
        for (p, o) in truth {
            self.truth_points.push(p);
            self.truth_obstacle.push(o);
        }
        self.truth_offsets.push(self.truth_points.len() as i64);
    }

    /// Appends another split of the same grid (its trials and steps after ours).
    pub fn append(&mut self, other: Split) {
        assert_eq!((self.height, self.width), (other.height, other.width), "splits of different grids");
        let (trials, points) = (self.trials() as i64, self.truth_points.len() as i64);
        if self.has_heights() && other.has_heights() {
            let base = self.heights.len() as i64;
            self.height_offsets.extend(other.height_offsets.iter().skip(1).map(|o| o + base));
            self.heights.extend(other.heights);
        } else {
            // One split without heights: the whole reads as occupancy only.
            self.heights.clear();
            self.height_offsets.clear();
        }
        self.seen = match (self.seen.take(), other.seen) {
            (Some(mut a), Some(b)) => {
                a.extend(b);
                Some(a)
            }
            _ => None,
        };
        self.maps.extend(other.maps);
        self.states.extend(other.states);
        self.step_trial.extend(other.step_trial.iter().map(|t| t + trials));
        self.truth_offsets.extend(other.truth_offsets.iter().skip(1).map(|o| o + points));
        self.truth_points.extend(other.truth_points);
        self.truth_obstacle.extend(other.truth_obstacle);
        self.free.extend(other.free);
        self.trial_seeds.extend(other.trial_seeds);
    }

    /// The split as safetensors bytes.
    pub fn to_safetensors(&self) -> Vec<u8> {
        let (n, t, h, w) = (self.steps(), self.trials(), self.height, self.width);
        let mut parts: Vec<(&str, &str, Vec<usize>, &[u8])> = vec![
            ("free", "U8", vec![t, h, w / 8], &self.free),
            ("maps", "U8", vec![n, h, w / 8], &self.maps),
            ("states", "F32", vec![n, 7], bytemuck::cast_slice(&self.states)),
            ("step_trial", "I64", vec![n], bytemuck::cast_slice(&self.step_trial)),
            ("trial_seeds", "I64", vec![t], bytemuck::cast_slice(&self.trial_seeds)),
            ("truth_offsets", "I64", vec![n + 1], bytemuck::cast_slice(&self.truth_offsets)),
            (
                "truth_points",
                "F32",
                vec![self.truth_points.len(), 2],
                bytemuck::cast_slice(&self.truth_points),
            ),
            ("truth_obstacle", "U8", vec![self.truth_obstacle.len()], &self.truth_obstacle),
        ];
        if self.has_heights() {
            parts.push(("heights", "U8", vec![self.heights.len()], &self.heights));
            parts.push(("height_offsets", "I64", vec![n + 1], bytemuck::cast_slice(&self.height_offsets)));
        }
        if let Some(seen) = &self.seen {
            parts.push(("seen", "U8", vec![n, h, w / 8], seen));
        }
        let mut header = serde_json::Map::new();
        let mut offset = 0usize;
        for (name, dtype, shape, bytes) in &parts {
            header.insert(
                (*name).into(),
                json!({ "dtype": dtype, "shape": shape, "data_offsets": [offset, offset + bytes.len()] }),
            );
            offset += bytes.len();
        }
        header.insert("__metadata__".into(), json!({ "format": FORMAT }));
        let mut text = serde_json::to_string(&header).expect("a JSON map serializes");
        while (8 + text.len()) % 8 != 0 {
            text.push(' ');
        }
        let mut out = Vec::with_capacity(8 + text.len() + offset);
        out.extend_from_slice(&(text.len() as u64).to_le_bytes());
        out.extend_from_slice(text.as_bytes());
        for (_, _, _, bytes) in parts {
            out.extend_from_slice(bytes);
        }
        out
    }

    /// Reads a split; every inconsistency is an error naming the tensor.
    pub fn from_safetensors(bytes: &[u8]) -> Result<Split, String> {
        if bytes.len() < 8 {
            return Err("file is shorter than a safetensors header".into());
        }
        let hlen = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
        let body = 8usize
            .checked_add(hlen)
            .filter(|&e| e <= bytes.len())
            .ok_or("header length runs past the end of the file (truncated?)")?;
        let header: serde_json::Map<String, serde_json::Value> =
            serde_json::from_slice(&bytes[8..body]).map_err(|e| format!("header is not JSON: {e}"))?;
        let data = &bytes[body..];
        let get = |name: &str, dtype: &str, rank: usize| -> Result<(Vec<usize>, &[u8]), String> {
            let t = header.get(name).ok_or_else(|| format!("tensor {name} is missing"))?;
            if t["dtype"] != dtype {
                return Err(format!("tensor {name} is {}, expected {dtype}", t["dtype"]));
            }
            let shape: Vec<usize> = serde_json::from_value(t["shape"].clone())
                .map_err(|e| format!("tensor {name}: shape: {e}"))?;
            let off: [usize; 2] = serde_json::from_value(t["data_offsets"].clone())
                .map_err(|e| format!("tensor {name}: offsets: {e}"))?;
            if shape.len() != rank {
                return Err(format!("tensor {name} has rank {}, expected {rank}", shape.len()));
            }
            let size = match dtype {
                "U8" => 1,
                "F32" => 4,
                _ => 8,
            };
            if off[1] < off[0]
                || off[1] > data.len()
                || off[1] - off[0] != shape.iter().product::<usize>() * size
            {
                return Err(format!(
                    "tensor {name}: data {:?} does not fit shape {shape:?} in a {}-byte body (truncated?)",
                    off,
                    data.len()
                ));
            }
            Ok((shape, &data[off[0]..off[1]]))
        };
        let (ms, maps) = get("maps", "U8", 3)?;
        let (fs, free) = get("free", "U8", 3)?;
        let (_, states) = get("states", "F32", 2)?;
        let (_, step_trial) = get("step_trial", "I64", 1)?;
        let (_, seeds) = get("trial_seeds", "I64", 1)?;
        let (_, offsets) = get("truth_offsets", "I64", 1)?;
        let (_, points) = get("truth_points", "F32", 2)?;
        let points: Vec<[f32; 2]> = bytemuck::pod_collect_to_vec(points);
        let truth_obstacle = match header.contains_key("truth_obstacle") {
            true => get("truth_obstacle", "U8", 1)?.1.to_vec(),
            false => vec![UNKNOWN_OBSTACLE; points.len()],
        };
        if truth_obstacle.len() != points.len() {
            return Err(format!(
                "truth_obstacle has {} entries for {} truth points",
                truth_obstacle.len(),
                points.len()
            ));
        }
        let (heights, height_offsets) = match header.contains_key("height_offsets") {
            true => (
                get("heights", "U8", 1)?.1.to_vec(),
                bytemuck::pod_collect_to_vec(get("height_offsets", "I64", 1)?.1),
            ),
            false => (Vec::new(), Vec::new()),
        };
        let seen = match header.contains_key("seen") {
            true => {
                let (ss, seen) = get("seen", "U8", 3)?;
                if ss != ms {
                    return Err(format!("tensor seen has shape {ss:?}, the maps {ms:?}"));
                }
                Some(seen.to_vec())
            }
            false => None,
        };
        let split = Split {
            height: ms[1],
            width: ms[2] * 8,
            maps: maps.to_vec(),
            states: bytemuck::pod_collect_to_vec(states),
            step_trial: bytemuck::pod_collect_to_vec(step_trial),
            truth_offsets: bytemuck::pod_collect_to_vec(offsets),
            truth_points: points,
            truth_obstacle,
            heights,
            height_offsets,
            seen,
            free: free.to_vec(),
            trial_seeds: bytemuck::pod_collect_to_vec(seeds),
        };
        let n = split.steps();
        if ms[0] != n || split.step_trial.len() != n || split.truth_offsets.len() != n + 1 {
            return Err(format!(
                "maps, states, step_trial and truth_offsets disagree on the step count ({n})"
            ));
        }
        if fs[1..] != ms[1..] || fs[0] != split.trials() {
            return Err("free does not match the grid or the trial count".into());
        }
        if split.step_trial.iter().any(|&t| t < 0 || t as usize >= split.trials()) {
            return Err("step_trial points past the trials".into());
        }
        if split.truth_offsets.windows(2).any(|w| w[1] < w[0])
            || split.truth_offsets.last().copied() != Some(split.truth_points.len() as i64)
        {
            return Err("truth_offsets are not a partition of truth_points".into());
        }
        if split.has_heights() {
            let partition = split.height_offsets.len() == n + 1
                && split.height_offsets.first() == Some(&0)
                && split.height_offsets.windows(2).all(|w| w[1] >= w[0])
                && split.height_offsets.last().copied() == Some(split.heights.len() as i64);
            if !partition {
                return Err("height_offsets are not a partition of heights over the steps".into());
            }
            let occupied = |k: usize| {
                split.maps[k * split.packed()..(k + 1) * split.packed()]
                    .iter()
                    .map(|b| b.count_ones() as i64)
                    .sum::<i64>()
            };
            if let Some(k) =
                (0..n).find(|&k| split.height_offsets[k + 1] - split.height_offsets[k] != occupied(k))
            {
                return Err(format!("step {k}: heights do not match its map's occupied cells"));
            }
        }
        Ok(split)
    }

    pub fn load(path: &Path) -> Result<Split, String> {
        let bytes = std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        Split::from_safetensors(&bytes).map_err(|e| format!("{}: {e}", path.display()))
    }
}

pub use shared_types::files::atomic_write as write_atomic;

#[cfg(test)]
mod tests {
    use super::*;

    const FREE: [u8; 16] = [1, 1, 0, 1, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 1, 1];

    fn sample() -> Split {
        let mut s = Split::new(2, 8);
        let t = s.push_trial(7, &FREE);
        let mut map = [0u8; 16];
        map[3] = 1;
        map[9] = 47;
        s.push_step(t, &map, [1.0, 2.0, 0.1, 0.2, 4.0, 4.0, 0.5], [[0.5, 0.5], [0.6, 0.6]]);
        s.push_step(t, &[1; 16], [1.1, 2.0, 0.1, 0.2, 4.0, 4.0, 0.5], []);
        s.push_labelled_step(
            t,
            &map,
            [1.2, 2.0, 0.1, 0.2, 4.0, 4.0, 0.5],
            [([0.5, 0.5], 0), ([2.0, 2.0], 3)],
        );
        s
    }

    #[test]
    fn round_trips_through_safetensors() {
        let s = sample();
        let back = Split::from_safetensors(&s.to_safetensors()).unwrap();
        assert_eq!(back, s);
        assert_eq!(back.truth(0).len(), 2);
        assert!(back.truth(1).is_empty());
        assert_eq!(back.truth_obstacles(0), [UNKNOWN_OBSTACLE; 2]);
        assert_eq!(back.truth_obstacles(2), [0, 3]);
        let mut out = [9u8; 16];
        back.free_of(1, &mut out);
        assert_eq!(out, FREE);
        back.map(0, &mut out);
        assert_eq!(
            out.iter().enumerate().filter(|(_, c)| **c != 0).map(|(i, c)| (i, *c)).collect::<Vec<_>>(),
            [(3, 1), (9, 47)]
        );
    }

    #[test]
    fn appending_keeps_indices_consistent() {
        let mut a = sample();
        a.append(sample());
        let back = Split::from_safetensors(&a.to_safetensors()).unwrap();
        assert_eq!((back.steps(), back.trials()), (6, 2));
        assert_eq!(back.step_trial, [0, 0, 0, 1, 1, 1]);
        assert_eq!(back.truth(3).len(), 2);
        assert!(back.truth(4).is_empty());
        assert_eq!(back.truth_obstacles(5), [0, 3]);
    }

    #[test]
    fn the_seen_floor_round_trips_and_a_split_without_it_drops_it_from_the_whole() {
        let mut s = Split::new(2, 8);
        s.record_seen();
        let t = s.push_trial(7, &FREE);
        for k in 0..2u8 {
            s.push_step(t, &[0; 16], [0.0; 7], [[0.5, 0.5]]);
            s.push_seen(&FREE.map(|c| c ^ (k & 1)));
        }
        let back = Split::from_safetensors(&s.to_safetensors()).unwrap();
        assert!(back.has_seen());
        let mut out = [9u8; 16];
        back.seen_of(1, &mut out);
        assert_eq!(out, FREE.map(|c| c ^ 1));
        assert!(!sample().has_seen());
        sample().seen_of(0, &mut out);
        assert_eq!(out, [0; 16]);
        let mut both = back.clone();
        both.append(back.clone());
        both.seen_of(3, &mut out);
        assert_eq!((both.has_seen(), out), (true, FREE.map(|c| c ^ 1)));
        both.append(sample());
        assert!(!both.has_seen());
        // A seen tensor that is not one map per step is refused by name.
        let mut bad = back;
        bad.seen.as_mut().unwrap().push(0);
        let err = Split::from_safetensors(&bad.to_safetensors()).unwrap_err();
        assert!(err.contains("seen"), "{err}");
    }

    #[test]
    fn truncated_or_foreign_files_are_errors() {
        let bytes = sample().to_safetensors();
        for cut in [0, 5, 20, bytes.len() - 3] {
            assert!(Split::from_safetensors(&bytes[..cut]).is_err(), "cut at {cut}");
        }
        assert!(Split::from_safetensors(b"\x10\0\0\0\0\0\0\0{not json at all}").is_err());
    }

    #[test]
    fn files_without_obstacle_labels_read_back_as_unknown() {
        let s = sample();
        let mut bytes = s.to_safetensors();
        // Rename the tensor in the header (same length), as a file written before it existed.
        let at = bytes.windows(14).position(|w| w == b"truth_obstacle").unwrap();
        bytes[at..at + 14].copy_from_slice(b"former_unused_");
        let old = Split::from_safetensors(&bytes).unwrap();
        assert_eq!(old.truth_obstacle, vec![UNKNOWN_OBSTACLE; s.truth_points.len()]);
        assert_eq!(old.truth_points, s.truth_points);
    }

    #[test]
    fn files_without_heights_read_as_occupancy_and_bad_heights_are_errors() {
        let s = sample();
        let bytes = s.to_safetensors();
        // As a file written before heights: the tensors renamed (same length).
        let mut old = bytes.clone();
        let at = old.windows(14).position(|w| w == b"height_offsets").unwrap();
        old[at..at + 14].copy_from_slice(b"former_unused_");
        let back = Split::from_safetensors(&old).unwrap();
        assert!(!back.has_heights());
        let mut out = [0u8; 16];
        back.map(0, &mut out);
        assert_eq!((out[3], out[9]), (1, 1));
        // Appending one without heights to one with drops them for the whole.
        let mut both = sample();
        both.append(back);
        assert!(!both.has_heights());
        both.map(0, &mut out);
        assert_eq!(out[9], 1);
        // Heights that do not match the map's occupied cells are refused.
        let mut bad = sample();
        bad.heights.push(3);
        *bad.height_offsets.last_mut().unwrap() += 1;
        let err = Split::from_safetensors(&bad.to_safetensors()).unwrap_err();
        assert!(err.contains("heights do not match"), "{err}");
    }
}
