//! Every generated shader variant parses and validates with naga (no GPU needed).

use slidemap::ensemble::{layout::shader_source, Precision};
use slidemap::model::Backlash;
use wgpu::naga;

#[test]
fn every_shader_variant_validates() {
    for precision in [Precision::F32, Precision::F64] {
        for (backlash, record) in [
            (Backlash::Cubic, false),
            (Backlash::Deadzone, false),
            (Backlash::Cubic, true),
            (Backlash::Deadzone, true),
        ] {
            let src = shader_source(precision, backlash, record);
            let module = naga::front::wgsl::parse_str(&src).unwrap_or_else(|e| {
                panic!(
                    "{precision:?}/{backlash:?}/{record}: {}",
                    e.emit_to_string(&src)
                )
            });
            let mut validator = naga::valid::Validator::new(
                naga::valid::ValidationFlags::all(),
                naga::valid::Capabilities::FLOAT64,
            );
            if let Err(e) = validator.validate(&module) {
                panic!(
                    "{precision:?}/{backlash:?}/{record}: {}",
                    e.emit_to_string(&src)
                );
            }
        }
    }
}
