//! The layout test, without a GPU: naga parses every generated shader
//! variant and its reflection is compared with the Rust side, struct by
//! struct (member names, types, offsets and sizes), binding by binding
//! (group, index, address space, access, element type) and constant by
//! constant (every field index of the field table).

use slidemap::core::fields::Kind;
use slidemap::ensemble::gpu::layout::{
    constants, index_constant, shader_source, Config, Elem, Kernel, Layout, Space, BINDINGS,
};
use slidemap::ensemble::Precision;
use wgpu::naga;

fn module(k: Kernel) -> naga::Module {
    let src = shader_source(k);
    naga::front::wgsl::parse_str(&src).unwrap_or_else(|e| panic!("{}", e.emit_to_string(&src)))
}

fn named_struct<'a>(m: &'a naga::Module, name: &str) -> (&'a [naga::StructMember], u32) {
    m.types
        .iter()
        .find_map(|(_, t)| match (&t.name, &t.inner) {
            (Some(n), naga::TypeInner::Struct { members, span }) if n == name => {
                Some((members.as_slice(), *span))
            }
            _ => None,
        })
        .unwrap_or_else(|| panic!("the shader has no struct {name}"))
}

fn real_scalar(p: Precision) -> naga::Scalar {
    match p {
        Precision::F32 => naga::Scalar::F32,
        Precision::F64 => naga::Scalar::F64,
    }
}

/// The naga type a field of this kind must have, with its size and alignment
/// under WGSL's layout rules.
fn expected(kind: Kind, p: Precision) -> (naga::TypeInner, u32, u32) {
    let w = match p {
        Precision::F32 => 4,
        Precision::F64 => 8,
    };
    match kind {
        Kind::Real => (naga::TypeInner::Scalar(real_scalar(p)), w, w),
        Kind::Count => (naga::TypeInner::Scalar(naga::Scalar::U32), 4, 4),
        Kind::Flag => (naga::TypeInner::Scalar(naga::Scalar::BOOL), 4, 4),
        Kind::Vec3 => (
            naga::TypeInner::Vector {
                size: naga::VectorSize::Tri,
                scalar: real_scalar(p),
            },
            3 * w,
            4 * w,
        ),
        Kind::Ring(_) => unreachable!(),
    }
}

#[test]
fn config_matches_the_repr_c_struct() {
    for k in Kernel::all() {
        let m = module(k);
        let (members, span) = named_struct(&m, "Config");
        let names: Vec<_> = members.iter().map(|x| x.name.clone().unwrap()).collect();
        let want: Vec<_> = Config::FIELDS.iter().map(|f| f.0.to_string()).collect();
        assert_eq!(names, want);
        for (mem, (name, offset)) in members.iter().zip(Config::FIELDS) {
            assert_eq!(mem.offset as usize, *offset, "Config.{name}");
            assert_eq!(
                m.types[mem.ty].inner,
                naga::TypeInner::Scalar(naga::Scalar::U32),
                "Config.{name}"
            );
        }
        assert_eq!(span as usize, std::mem::size_of::<Config>());
    }
}

#[test]
fn record_structs_match_the_field_table() {
    let layout = Layout::new();
    for k in Kernel::all() {
        let (p, m) = (k.precision, module(k));
        for block in layout.blocks() {
            let (members, span) = named_struct(&m, block.name);
            let scalars: Vec<_> = block
                .fields
                .iter()
                .filter(|f| !matches!(f.kind, Kind::Ring(_)))
                .collect();
            assert_eq!(members.len(), scalars.len(), "{}", block.name);
            let mut offset = 0u32;
            let mut align = 1u32;
            for (mem, f) in members.iter().zip(&scalars) {
                let (ty, size, a) = expected(f.kind, p);
                offset = offset.div_ceil(a) * a;
                align = align.max(a);
                let what = format!("{p:?} {}.{}", block.name, f.name);
                assert_eq!(mem.name.as_deref(), Some(f.name), "{what}");
                assert_eq!(m.types[mem.ty].inner, ty, "{what}");
                assert_eq!(mem.offset, offset, "{what}");
                offset += size;
            }
            assert_eq!(span, offset.div_ceil(align) * align, "{}", block.name);
        }
    }
}

#[test]
fn bindings_match_the_host_table() {
    for k in Kernel::all() {
        let (p, m) = (k.precision, module(k));
        let mut seen = 0;
        for (_, g) in m.global_variables.iter() {
            let Some(rb) = &g.binding else { continue };
            seen += 1;
            assert_eq!(rb.group, 0);
            let (name, space) = BINDINGS[rb.binding as usize];
            assert_eq!(g.name.as_deref(), Some(name), "binding {}", rb.binding);
            let inner = &m.types[g.ty].inner;
            match space {
                Space::Uniform => {
                    assert_eq!(g.space, naga::AddressSpace::Uniform, "{name}");
                    assert_eq!(m.types[g.ty].name.as_deref(), Some("Config"));
                }
                Space::Storage { elem, writable } => {
                    let access = if writable {
                        naga::StorageAccess::LOAD | naga::StorageAccess::STORE
                    } else {
                        naga::StorageAccess::LOAD
                    };
                    assert_eq!(g.space, naga::AddressSpace::Storage { access }, "{name}");
                    let naga::TypeInner::Array { base, .. } = inner else {
                        panic!("{name} is not an array");
                    };
                    let want = match elem {
                        Elem::Real => naga::TypeInner::Scalar(real_scalar(p)),
                        Elem::U32 => naga::TypeInner::Scalar(naga::Scalar::U32),
                        Elem::Real4 => naga::TypeInner::Vector {
                            size: naga::VectorSize::Quad,
                            scalar: real_scalar(p),
                        },
                    };
                    assert_eq!(m.types[*base].inner, want, "{name}");
                }
            }
        }
        assert_eq!(seen, BINDINGS.len());
    }
}

fn u32_constant(m: &naga::Module, name: &str) -> u32 {
    let c = m
        .constants
        .iter()
        .find(|(_, c)| c.name.as_deref() == Some(name))
        .unwrap_or_else(|| panic!("the shader has no constant {name}"))
        .1;
    match m.global_expressions[c.init] {
        naga::Expression::Literal(naga::Literal::U32(v)) => v,
        ref e => panic!("{name} = {e:?}"),
    }
}

#[test]
fn every_field_index_and_constant_matches() {
    let layout = Layout::new();
    for k in Kernel::all() {
        let m = module(k);
        for block in layout.blocks() {
            for f in &block.fields {
                let name = index_constant(block, f);
                assert_eq!(u32_constant(&m, &name) as usize, f.index, "{name}");
            }
        }
        for (name, ty, value) in constants(k) {
            if ty == "u32" {
                let want: u32 = value.trim_end_matches('u').parse().unwrap();
                assert_eq!(u32_constant(&m, &name), want, "{name}");
            }
        }
    }
}
