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

/// The model kernel (the generated WGSL and shaders/model.wgsl) validates
/// for every shipped model in f32 and f64.
#[test]
fn every_model_kernel_validates() {
    use slidemap::core::system::{System, SHIPPED};
    use slidemap::ensemble::gpu::model::kernel_source;
    use slidemap::ensemble::model::ModelJob;
    for (name, _) in SHIPPED {
        let sys = System::shipped(name).unwrap();
        for precision in [slidemap::Precision::F32, slidemap::Precision::F64] {
            let job = ModelJob {
                system: &sys,
                params: vec![sys.defaults()],
                x0: vec![sys.start.clone()],
                steps: vec![0.1],
                transient_steps: 1,
                window_steps: 1,
                strobe_every: 0,
                event_cap: 8,
                period_max: 16,
                lyapunov: false,
                precision,
            };
            let src = kernel_source(&job, precision);
            let module = naga::front::wgsl::parse_str(&src)
                .unwrap_or_else(|e| panic!("{name} {precision:?}: {}", e.emit_to_string(&src)));
            let mut validator = naga::valid::Validator::new(
                naga::valid::ValidationFlags::all(),
                naga::valid::Capabilities::FLOAT64,
            );
            if let Err(e) = validator.validate(&module) {
                panic!("{name} {precision:?}: {}", e.emit_to_string(&src));
            }
        }
    }
}

/// The WGSL generated from every shipped model validates in f32 and f64,
/// with an entry point that calls each of its functions.
#[test]
fn every_model_generates_valid_wgsl() {
    use slidemap::core::system::{wgsl, System, SHIPPED};
    for (name, _) in SHIPPED {
        let sys = System::shipped(name).unwrap();
        for f64 in [false, true] {
            let n = sys.dimension();
            let np = sys.params.len().max(1);
            let mut src = wgsl::source(&sys, f64);
            src.push_str(&format!(
                "@group(0) @binding(0) var<storage, read_write> out: array<real>;\n\
                 @compute @workgroup_size(1) fn main() {{\n\
                 var x: array<real, {n}>;\n var p: array<real, {np}>;\n\
                 let f = m_field_minus(real(0.5), x, p);\n\
                 let g = m_field_plus(real(0.5), x, p);\n\
                 let s = m_field_sliding(real(0.5), x, p);\n\
                 let j = m_jacobian_sliding(real(0.5), x, p);\n\
                 let k = m_jacobian_minus(real(0.5), x, p);\n\
                 let l = m_jacobian_plus(real(0.5), x, p);\n\
                 let w = m_switching(real(0.5), x, p);\n\
                 out[0] = f[0] + g[0] + s[0] + j[0] + k[0] + l[0] + w[0];\n}}\n"
            ));
            let module = naga::front::wgsl::parse_str(&src)
                .unwrap_or_else(|e| panic!("{name} f64={f64}: {}", e.emit_to_string(&src)));
            let mut validator = naga::valid::Validator::new(
                naga::valid::ValidationFlags::all(),
                naga::valid::Capabilities::FLOAT64,
            );
            if let Err(e) = validator.validate(&module) {
                panic!("{name} f64={f64}: {}", e.emit_to_string(&src));
            }
        }
    }
}
