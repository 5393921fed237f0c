//! Diagnostic: how much of the perceived map is free space, per step of closed-loop trials, to
//! compare map settings (`perception.open_corner`, ...) before training on them.
//!
//! `cargo run --release -p gmipc-eval --example map_dump -- MODEL SCENARIO FIRST_SEED TRIALS [CONFIG] > maps.csv`
//!
//! MODEL may be `oracle`, so that every setting is driven the same way. Rows: trial, step,
//! occupied cells, those of them the ground truth calls certainly free (Omega_neg), and the
//! visible obstacles' V_t samples whose cell is occupied, of all of them (the map's recall).

mod dump;

fn main() {
    let mut dump = dump::Dump::from_args("map_dump");
    dump.header("trial,step,occupied,free_occupied,samples,samples_on_occupied");
    dump.run(|t, sim, s, emit| {
        if !shared_types::heights::any_occupied(s.cells) {
            return;
        }
        let free = sim.truth().free_cells();
        let occupied = s.cells.iter().filter(|&&c| c != 0).count();
        let spurious = s.cells.iter().zip(free).filter(|&(&c, &f)| c != 0 && f == 1).count();
        let on = s
            .truth_points
            .iter()
            .filter(|p| s.map.grid.cell_of(p.x, p.y).is_some_and(|i| s.cells[i] != 0))
            .count();
        emit(format_args!("{t},{},{occupied},{spurious},{},{on}", s.seq, s.truth_points.len()));
    });
}
