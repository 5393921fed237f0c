//! Grouped bar charts: the tables' figures and every benchmark's PNG.

use crate::canvas::{BLACK, Canvas, Rgb};

const SIZE: u32 = 640;
const COLOURS: [Rgb; 4] = [[120, 60, 170], [230, 140, 30], [40, 140, 200], [90, 170, 80]];

/// How bar heights are scaled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scale {
    /// All bars against the largest value (comparable across groups).
    Shared,
    /// Each group against its own largest value (groups in different units or orders of
    /// magnitude); each group's label says its maximum.
    PerGroup,
}

/// One group per entry of `groups`, one bar per series (a missing value is left out), each bar
/// labelled with its value.
pub fn grouped_bars(
    title: &str,
    series: &[&str],
    groups: &[(String, Vec<Option<f64>>)],
    scale: Scale,
) -> Canvas {
    let mut c = Canvas::new(SIZE, 0.0, 1.0);
    let top_of =
        |v: &[Option<f64>]| v.iter().flatten().copied().filter(|x| x.is_finite()).fold(0.0, f64::max);
    let shared = groups.iter().map(|(_, v)| top_of(v)).fold(0.0, f64::max).max(1e-12);
    c.text(10, 10, title, BLACK, 2);
    let legend = (SIZE as i64 - 20) / series.len().max(1) as i64;
    for (i, m) in series.iter().enumerate() {
        let x = 10 + legend.min(160) * i as i64;
        for dx in 0..14 {
            for dy in 0..14 {
                c.set(x + dx, 40 + dy, COLOURS[i % COLOURS.len()]);
            }
        }
        c.text(x + 20, 42, &m.to_uppercase(), BLACK, 1);
    }
    if scale == Scale::Shared {
        c.text(SIZE as i64 - 150, 62, &format!("MAX {}", fmt(shared)), BLACK, 1);
    }
    let (base, height) = (580i64, 460.0);
    let width = (SIZE as i64 - 20) / groups.len().max(1) as i64;
    let bar = ((width - 12) / series.len().max(1) as i64).clamp(4, 40);
    for (g, (name, values)) in groups.iter().enumerate() {
        let x0 = 10 + g as i64 * width;
        let top = if scale == Scale::Shared { shared } else { top_of(values).max(1e-12) };
        for (i, v) in values.iter().enumerate() {
            let Some(v) = v.filter(|v| v.is_finite()) else { continue };
            let h = (v / top * height).round().max(1.0) as i64;
            let x = x0 + i as i64 * bar;
            for dx in 0..bar - 4 {
                for dy in 0..h {
                    c.set(x + dx, base - dy, COLOURS[i % COLOURS.len()]);
                }
            }
            // Values alternate height so neighbours' labels do not overlap on narrow bars.
            let lift = if bar < 36 && i % 2 == 1 { 22 } else { 12 };
            c.text(x, base - h - lift, &fmt(v), BLACK, 1);
        }
        let chars = ((width - 4) / 6).max(1) as usize;
        let label: String = name.to_uppercase().chars().take(chars).collect();
        c.text(x0, base + 10, &label, BLACK, 1);
        if scale == Scale::PerGroup {
            c.text(
                x0,
                base + 24,
                &format!("MAX {}", fmt(top)).chars().take(chars).collect::<String>(),
                BLACK,
                1,
            );
        }
    }
    c
}

/// A value in at most about six characters.
fn fmt(v: f64) -> String {
    match v.abs() {
        a if a >= 1000.0 => format!("{v:.0}"),
        a if a >= 10.0 => format!("{v:.1}"),
        a if a >= 0.1 => format!("{v:.2}"),
        _ => format!("{v:.3}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pixels of `colour` in column `x` from the baseline up.
    fn column_height(c: &Canvas, x: u32, colour: Rgb) -> u32 {
        (0..=580).rev().take_while(|&y| c.pixel(x, y) == colour).count() as u32
    }

    #[test]
    fn bars_are_as_tall_as_their_values() {
        let groups =
            vec![("a".to_owned(), vec![Some(1.0), Some(2.0)]), ("b".to_owned(), vec![None, Some(4.0)])];
        let c = grouped_bars("T", &["x", "y"], &groups, Scale::Shared);
        // Group width 310, bar 40: the first bar starts at x = 10, the second at 50.
        assert_eq!(column_height(&c, 12, COLOURS[0]), 115);
        assert_eq!(column_height(&c, 52, COLOURS[1]), 230);
        assert_eq!(column_height(&c, 320 + 42, COLOURS[1]), 460);
        // The missing value draws nothing.
        assert_eq!(column_height(&c, 322, COLOURS[0]), 0);
        let c = grouped_bars("T", &["x", "y"], &groups, Scale::PerGroup);
        assert_eq!(column_height(&c, 52, COLOURS[1]), 460);
        assert_eq!(column_height(&c, 320 + 42, COLOURS[1]), 460);
    }
}
