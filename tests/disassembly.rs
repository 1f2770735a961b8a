//! The machine code of the CPU block kernels has no masked stores: on AVX2
//! a masked vector store is `vmaskmov`, microcoded on AMD's Zen 1 to 3 (12
//! cycles each), and LLVM makes one of a lane loop that writes back a lane
//! it read (see `slidemap::core::lanes`). This reads the release build's
//! disassembly, so that a new toolchain or a new line of code cannot bring
//! them back unseen: the built-in model's block loops (every SIMD copy) and
//! the models' compiled tapes, built for AVX2 as a run on an AVX2 CPU
//! builds them. Masked loads are one cheap instruction and allowed.

use slidemap::core::system::{System, SHIPPED};

/// The AT&T disassembly of `file` by `objdump`, with demangled names.
fn disassembly(file: &std::path::Path) -> String {
    let out = std::process::Command::new("objdump")
        .args(["-d", "--no-show-raw-insn", "-C"])
        .arg(file)
        .output()
        .unwrap_or_else(|e| {
            panic!("objdump (binutils) could not run: {e}; it comes with the linker cargo uses")
        });
    assert!(
        out.status.success(),
        "objdump {}: {}",
        file.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("objdump writes text")
}

/// The masked vector stores in the functions whose names `ours` takes, as
/// "function: instruction" lines. In AT&T syntax a store's memory operand
/// comes last, so the instruction ends in `)`.
fn masked_stores(text: &str, ours: impl Fn(&str) -> bool) -> Vec<String> {
    let mut function = "";
    let mut found = Vec::new();
    for line in text.lines() {
        if let Some(name) = line.strip_suffix(">:").and_then(|l| l.split_once(" <")) {
            function = name.1;
            continue;
        }
        let Some(instruction) = line.split_once(":\t").map(|p| p.1.trim()) else {
            continue;
        };
        let mnemonic = instruction.split_whitespace().next().unwrap_or("");
        let masked = mnemonic.starts_with("vmaskmov") || mnemonic.starts_with("vpmaskmov");
        if masked && instruction.ends_with(')') && ours(function) {
            found.push(format!("{function}: {instruction}"));
        }
    }
    found
}

/// Whether this test can read the code it checks: an optimised build (a
/// debug build makes no vector code) on x86-64, where the AVX2 copies exist.
fn checkable() -> bool {
    if cfg!(debug_assertions) || !cfg!(target_arch = "x86_64") {
        crate::common::skipped("the disassembly checks need a release build on x86-64");
        return false;
    }
    true
}

#[test]
fn the_block_loops_have_no_masked_stores() {
    if !checkable() {
        return;
    }
    let binary = std::path::Path::new(env!("CARGO_BIN_EXE_slidemap"));
    let text = disassembly(binary);
    let copies = ["run_block_avx2", "run_block_avx512"];
    for copy in copies {
        let count = text.matches(&format!("::{copy}>:")).count();
        // One per precision, lane count, backlash law and spectrum choice
        // that runs: the check reads something.
        assert!(count >= 4, "{copy}: {count} copies in the binary");
    }
    let found = masked_stores(&text, |f| f.starts_with("slidemap::"));
    assert!(
        found.is_empty(),
        "{} masked stores in slidemap's code, first: {:?}",
        found.len(),
        &found[..found.len().min(5)]
    );
}

#[test]
fn the_models_compiled_tapes_have_no_masked_stores() {
    if !checkable() {
        return;
    }
    for (name, _) in SHIPPED {
        let system = System::shipped(name).unwrap();
        let library = match system.compile("avx2,fma") {
            Ok(library) => library,
            Err(why) if std::env::var_os("CI").is_none() => {
                crate::common::skipped(&format!("{name}'s tapes were not compiled: {why}"));
                continue;
            }
            Err(why) => panic!("{name}'s tapes were not compiled: {why}"),
        };
        let text = disassembly(&library.path);
        assert!(
            text.contains("_block_f32>:"),
            "{name}: no block code in {}",
            library.path.display()
        );
        let found = masked_stores(&text, |_| true);
        assert!(
            found.is_empty(),
            "{name}: {} masked stores, first: {:?}",
            found.len(),
            &found[..found.len().min(5)]
        );
    }
}

#[test]
fn a_masked_store_is_told_from_a_masked_load() {
    let text = "0000000000001000 <slidemap::ensemble::cpu::run_block_avx2>:\n\
                \x20   1000:\tvmaskmovps 0x180(%r15,%rcx,8),%ymm8,%ymm8\n\
                \x20   1008:\tvmaskmovpd %ymm0,%ymm7,0xb10(%rsp,%rcx,8)\n\
                \x20   1010:\tvpmaskmovd %ymm1,%ymm2,(%rax)\n\
                0000000000002000 <ab_glyph_rasterizer::raster::draw_line_avx2>:\n\
                \x20   2000:\tvmaskmovps %ymm0,%ymm1,(%rdi)\n";
    let found = masked_stores(text, |f| f.starts_with("slidemap::"));
    assert_eq!(
        found,
        [
            "slidemap::ensemble::cpu::run_block_avx2: vmaskmovpd %ymm0,%ymm7,0xb10(%rsp,%rcx,8)",
            "slidemap::ensemble::cpu::run_block_avx2: vpmaskmovd %ymm1,%ymm2,(%rax)",
        ]
    );
}
