//! The committed C header is exactly what the pinned cbindgen generates from src/ (the C ABI), and its
//! version macros are Cargo.toml's version (STYLE: "The header is generated … and committed").

use std::path::Path;
use std::process::Command;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// The cbindgen version pinned in cbindgen.toml (`# cbindgen-version = X.Y.Z`).
fn pinned_cbindgen() -> String {
    let toml = std::fs::read_to_string(Path::new(ROOT).join("cbindgen.toml")).unwrap();
    toml.lines()
        .find_map(|l| l.strip_prefix("# cbindgen-version = "))
        .expect("cbindgen.toml pins the generator with '# cbindgen-version = X.Y.Z'")
        .trim()
        .to_string()
}

fn header() -> String {
    std::fs::read_to_string(Path::new(ROOT).join("include/lgekf.h")).unwrap()
}

#[test]
fn committed_header_equals_what_the_pinned_cbindgen_generates() {
    let pinned = pinned_cbindgen();
    let install = format!("cargo install cbindgen --version {pinned} --locked");
    let version = Command::new("cbindgen")
        .arg("--version")
        .output()
        .unwrap_or_else(|e| panic!("cbindgen not found ({e}); install it: {install}"));
    let version = String::from_utf8_lossy(&version.stdout);
    assert_eq!(
        version.trim(),
        format!("cbindgen {pinned}"),
        "wrong cbindgen; install the pinned one: {install}"
    );
    let committed = header();
    // From src/lib.rs (the documented command) and from the whole crate (what a plain
    // `cbindgen --config cbindgen.toml` in the repo root does): both must give the committed file.
    for (label, input) in [("src/lib.rs", Some("src/lib.rs")), ("the crate", None)] {
        let out = std::env::temp_dir().join(format!("lgekf-header-{}.h", std::process::id()));
        let mut cmd = Command::new("cbindgen");
        cmd.current_dir(ROOT)
            .args(["--config", "cbindgen.toml", "--quiet", "--output"])
            .arg(&out);
        if let Some(input) = input {
            cmd.arg(input);
        }
        let run = cmd.output().unwrap();
        assert!(
            run.status.success(),
            "cbindgen failed: {}",
            String::from_utf8_lossy(&run.stderr)
        );
        let generated = std::fs::read_to_string(&out).unwrap();
        let _ = std::fs::remove_file(&out);
        if generated != committed {
            let first = generated
                .lines()
                .zip(committed.lines())
                .position(|(g, c)| g != c)
                .unwrap_or_else(|| generated.lines().count().min(committed.lines().count()));
            panic!(
                "include/lgekf.h is stale against cbindgen on {label} (first difference at line {}: \
                 generated {:?}, committed {:?}); regenerate it with \
                 `cbindgen --config cbindgen.toml --output include/lgekf.h src/lib.rs`",
                first + 1,
                generated.lines().nth(first).unwrap_or("<end>"),
                committed.lines().nth(first).unwrap_or("<end>"),
            );
        }
    }
    println!(
        "include/lgekf.h equals cbindgen {pinned} output ({} lines)",
        committed.lines().count()
    );
}

/// The value of `#define NAME value` in the header.
fn define(header: &str, name: &str) -> String {
    let prefix = format!("#define {name} ");
    header
        .lines()
        .find_map(|l| l.strip_prefix(&prefix))
        .unwrap_or_else(|| panic!("the header defines no {name}"))
        .trim()
        .to_string()
}

#[test]
fn header_version_macros_equal_the_cargo_version() {
    let h = header();
    let version = env!("CARGO_PKG_VERSION");
    let numeric = format!(
        "{}.{}.{}",
        define(&h, "LGEKF_VERSION_MAJOR"),
        define(&h, "LGEKF_VERSION_MINOR"),
        define(&h, "LGEKF_VERSION_PATCH")
    );
    assert_eq!(numeric, version, "numeric version macros");
    assert_eq!(
        define(&h, "LGEKF_VERSION_STRING"),
        format!("\"{version}\""),
        "LGEKF_VERSION_STRING (in cbindgen.toml's after_includes)"
    );
    assert!(define(&h, "LGEKF_ABI_VERSION").parse::<u32>().is_ok());
    println!("header version {numeric} = Cargo.toml {version}");
}
