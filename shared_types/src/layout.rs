//! The byte layout of every wire type, field by field, for the mirrors in other languages
//! (`gmipc schema --lang python|c` writes them from this). Offsets come from `offset_of!`, and a
//! test checks that each type's fields cover it exactly (the types are `Pod`: no padding), so a
//! field added in Rust and not here fails the build's tests instead of drifting.

use std::mem::offset_of;

use crate::services::WireType;

/// What one field holds: a scalar or one of the wire structs (by its Rust name).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    U32,
    U64,
    F32,
    Struct(&'static str),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Field {
    pub name: &'static str,
    pub offset: usize,
    pub kind: Kind,
    /// 1 for a scalar or struct, N for `[T; N]`.
    pub count: usize,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Layout {
    /// The Rust struct name (`Mixture`).
    pub name: &'static str,
    pub wire: WireType,
    pub fields: Vec<Field>,
}

macro_rules! layout {
    ($t:ident { $($f:ident : $kind:expr, $n:expr);* $(;)? }) => {
        Layout {
            name: stringify!($t),
            wire: WireType::of::<crate::$t>(),
            fields: vec![$(Field { name: stringify!($f), offset: offset_of!(crate::$t, $f), kind: $kind, count: $n }),*],
        }
    };
}

/// Every wire type, each after the types it contains.
pub fn all() -> Vec<Layout> {
    use Kind::*;
    let k = crate::limits::K_MAX;
    let stamps = crate::Stamp::COUNT;
    vec![
        layout!(Trace { seq: U64, 1; trial: U64, 1; stamps_ns: U64, stamps }),
        layout!(Point { x: F32, 1; y: F32, 1; z: F32, 1; pixel: U32, 1 }),
        layout!(Point2 { x: F32, 1; y: F32, 1 }),
        layout!(RobotState { position: F32, 2; velocity: F32, 2; goal: F32, 2; heading: F32, 1; radius: F32, 1 }),
        layout!(CameraPose { position: F32, 3; yaw: F32, 1 }),
        layout!(Intrinsics {
            width: U32, 1; height: U32, 1; fx: F32, 1; fy: F32, 1; cx: F32, 1; cy: F32, 1;
            range_min: F32, 1; range_max: F32, 1
        }),
        layout!(CloudHeader {
            trace: Struct("Trace"), 1; robot: Struct("RobotState"), 1; camera: Struct("CameraPose"), 1;
            intrinsics: Struct("Intrinsics"), 1; unused: U32, 1; reserved: U32, 1
        }),
        layout!(GridSpec { cells_x: U32, 1; cells_y: U32, 1; origin: F32, 2; cell_size: F32, 1; _reserved: U32, 1 }),
        layout!(OccupancyHeader {
            trace: Struct("Trace"), 1; robot: Struct("RobotState"), 1; grid: Struct("GridSpec"), 1;
            boxes: U32, 1; _reserved: U32, 1
        }),
        layout!(Component { mean: F32, 2; cov: F32, 3; weight: F32, 1 }),
        layout!(Mixture {
            trace: Struct("Trace"), 1; robot: Struct("RobotState"), 1; count: U32, 1; _reserved: U32, 1;
            components: Struct("Component"), k
        }),
        layout!(Command {
            trace: Struct("Trace"), 1; velocity: F32, 2; gamma: F32, 1; status: U32, 1;
            active_components: U32, 1; qp_iterations: U32, 1; solve_ns: U64, 1; solver_iterations: U32, 1;
            reserved: U32, 1
        }),
        layout!(TruthHeader {
            trace: Struct("Trace"), 1; robot: Struct("RobotState"), 1; collided: U32, 1;
            visible_obstacles: U32, 1; visible_footprint_area: F32, 1; _reserved: U32, 1
        }),
    ]
}

impl Layout {
    /// Bytes of one element of a field.
    pub fn element_size(kind: Kind, all: &[Layout]) -> Option<usize> {
        match kind {
            Kind::U32 | Kind::F32 => Some(4),
            Kind::U64 => Some(8),
            Kind::Struct(name) => all.iter().find(|l| l.name == name).map(|l| l.wire.size),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_layout_covers_its_type_exactly_and_names_only_earlier_structs() {
        let all = all();
        for (i, l) in all.iter().enumerate() {
            let mut at = 0;
            for f in &l.fields {
                assert_eq!(
                    f.offset, at,
                    "{}.{} starts at {} (a field missing before it?)",
                    l.name, f.name, f.offset
                );
                if let Kind::Struct(name) = f.kind {
                    assert!(
                        all[..i].iter().any(|e| e.name == name),
                        "{}.{}: {name} not listed before",
                        l.name,
                        f.name
                    );
                }
                at += Layout::element_size(f.kind, &all).unwrap() * f.count;
            }
            assert_eq!(
                at, l.wire.size,
                "{}: the fields end at {at}, the type is {} bytes",
                l.name, l.wire.size
            );
            assert!(l.wire.type_name.starts_with("gmipc::"), "{}", l.wire.type_name);
        }
        assert_eq!(all.len(), 13);
    }
}
