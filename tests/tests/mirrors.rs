//! The committed mirrors of the wire types (clients/python/gmipc_types.py, clients/c/gmipc_types.h)
//! are what `gmipc schema` writes today, and the other languages see the Rust layout: Python's
//! ctypes gives every size, alignment and offset of the Rust types, and the C header (whose
//! static asserts hold the offsets) compiles as C11 and as C++17.

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

#[test]
fn the_committed_mirrors_are_what_the_generator_writes() {
    for (file, text, lang) in [
        ("clients/python/gmipc_types.py", shared_types::mirrors::python(), "python"),
        ("clients/c/gmipc_types.h", shared_types::mirrors::c(), "c"),
    ] {
        let committed = std::fs::read_to_string(root().join(file)).unwrap();
        assert!(
            committed == text,
            "{file} is not what the Rust types give: run `target/release/gmipc schema --lang {lang} --out {file}`"
        );
    }
}

#[test]
fn python_ctypes_see_every_size_alignment_and_offset_of_the_rust_types() {
    let script = r#"
import ctypes, sys
sys.path.insert(0, sys.argv[1])
import gmipc_types as g
for c in g.ALL:
    print(c.__name__, ctypes.sizeof(c), ctypes.alignment(c))
    for name, _ in c._fields_:
        print(f"{c.__name__}.{name}", getattr(c, name).offset)
"#;
    let o = Command::new("python3")
        .args(["-c", script])
        .arg(root().join("clients/python"))
        .output()
        .expect("python3 (the README's client requirement) runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(String::from_utf8_lossy(&o.stdout), shared_types::mirrors::offsets_table());
    // Type names: what the iceoryx2 bindings match a service by.
    let names = Command::new("python3")
        .args(["-c", "import sys; sys.path.insert(0, sys.argv[1]); import gmipc_types as g; print(g.Mixture.type_name(), g.CloudHeader.type_name())"])
        .arg(root().join("clients/python"))
        .output()
        .unwrap();
    assert_eq!(String::from_utf8_lossy(&names.stdout).trim(), "gmipc::Mixture gmipc::CloudHeader");
}

#[test]
fn the_c_header_compiles_as_c_and_cpp_with_its_layout_asserts() {
    let dir = shared_types::files::ScratchDir::new("gmipc-mirrors").unwrap();
    let src = dir.join("use.c");
    std::fs::write(
        &src,
        "#include \"gmipc_types.h\"\n#include <stdio.h>\nint main(void) { gmipc_Mixture m = {0}; \
         printf(\"%zu %s\\n\", sizeof m, GMIPC_MIXTURE_TYPE_NAME); return 0; }\n",
    )
    .unwrap();
    let include = root().join("clients/c");
    for (compiler, lang) in [("cc", "c"), ("c++", "c++")] {
        let std = if lang == "c" { "-std=c11" } else { "-std=c++17" };
        let exe = dir.join(format!("use-{lang}"));
        let o = Command::new(compiler)
            .args([std, "-Wall", "-Werror", "-x", lang])
            .arg(&src)
            .arg("-I")
            .arg(&include)
            .arg("-o")
            .arg(&exe)
            .output()
            .unwrap_or_else(|e| panic!("{compiler} (it links the Rust binaries too): {e}"));
        assert!(o.status.success(), "{compiler}: {}", String::from_utf8_lossy(&o.stderr));
        let run = Command::new(&exe).output().unwrap();
        let want = format!("{} gmipc::Mixture\n", std::mem::size_of::<shared_types::Mixture>());
        assert_eq!(String::from_utf8_lossy(&run.stdout), want, "{lang}");
    }
}
