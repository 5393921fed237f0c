//! What an occupied cell's byte says: 0 free, 1..=255 occupied, the value coding the height of
//! the tallest return perception put in the cell. The height is what a 2-D map loses and what
//! tells an L-sofa's back (outer edge) from its seat (inner corner) and its arms (wing ends).
//! Readers that only want occupancy test `!= 0`.

/// Metres per code step: 0-2.54 m in 1 cm steps.
pub const HEIGHT_STEP: f32 = 0.01;

/// The largest code of a cell whose tallest return is under 5.5 cm: floor only (as the floor
/// inside a jittered box), nothing standing on it.
pub const FLOOR_ONLY: u8 = 6;

/// Whether a map (one byte per cell) has any occupied cell. Test this, never a code: a cell is
/// 1 only when it holds floor alone (sessions 18-19 took maps without such a cell as empty).
pub fn any_occupied(cells: &[u8]) -> bool {
    cells.iter().any(|&c| c != 0)
}

/// The byte of an occupied cell whose tallest return is `z` metres above the floor (1 for the
/// floor itself, a negative or non-finite height, or a stage that does not know heights).
pub fn height_code(z: f32) -> u8 {
    if z.is_finite() && z > 0.0 { 1 + (z / HEIGHT_STEP).round().min(254.0) as u8 } else { 1 }
}

/// The height (m) a cell's byte codes; `None` for a free cell.
pub fn code_height(code: u8) -> Option<f32> {
    (code != 0).then(|| f32::from(code - 1) * HEIGHT_STEP)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_round_trip_to_a_centimetre_and_never_read_free() {
        for z in [0.0f32, 0.004, 0.38, 0.46, 0.75, 0.9, 2.0, 2.54] {
            let c = height_code(z);
            assert_ne!(c, 0);
            assert!((code_height(c).unwrap() - z).abs() <= 0.005 + 1e-6, "{z} -> {c}");
        }
        assert_eq!(height_code(9.0), 255);
        assert_eq!(height_code(f32::NAN), 1);
        assert_eq!(height_code(-0.2), 1);
        assert_eq!(code_height(0), None);
    }
}
