//! Every generated shader variant parses and validates with naga (no GPU needed).

use slidemap::ensemble::gpu::layout::{shader_source, Kernel};
use wgpu::naga;

#[test]
fn every_shader_variant_validates() {
    for k in Kernel::all() {
        let src = shader_source(k);
        let module = naga::front::wgsl::parse_str(&src)
            .unwrap_or_else(|e| panic!("{k:?}: {}", e.emit_to_string(&src)));
        let mut validator = naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::FLOAT64 | naga::valid::Capabilities::SUBGROUP,
        );
        validator
            .subgroup_stages(naga::valid::ShaderStages::COMPUTE)
            .subgroup_operations(naga::valid::SubgroupOperationSet::VOTE);
        if let Err(e) = validator.validate(&module) {
            panic!("{k:?}: {}", e.emit_to_string(&src));
        }
    }
}
