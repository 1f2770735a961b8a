//! The wgpu backend for a model file: the model's WGSL (generated from its
//! graph) followed by `shaders/model.wgsl`, one thread per instance, the
//! states and tallies kept in storage buffers across dispatches of
//! [`STEPS_PER_DISPATCH`] steps (llvmpipe stops a shader's loops after
//! 65,535 iterations). Pipelines are cached by the model's hash.

use super::{device_error, storage, ErrorScopes, GpuContext, WORKGROUP};
use crate::core::progress::Progress;
use crate::core::real::Real;
use crate::core::system::basis::exponents_of;
use crate::core::system::wgsl;
use crate::ensemble::model::{period_of, ModelJob, ModelOutcome};
use crate::ensemble::{BackendError, Precision};
use std::sync::Arc;
use std::time::Instant;
use wgpu::util::DeviceExt;

/// Steps one dispatch takes (each with up to 256 pieces and events).
pub const STEPS_PER_DISPATCH: u32 = 128;
/// Values a tally holds per instance (`TALLY` in the kernel).
const TALLY: usize = 7;

/// The kernel's control block (`Control` in `shaders/model.wgsl`; keep in
/// sync).
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Control {
    count: u32,
    first: u32,
    steps: u32,
    transient: u32,
    period_steps: u32,
    event_cap: u32,
    /// Section points kept per instance: enough to find a period up to
    /// the job's `period_max`.
    ring: u32,
    /// With the spectrum, the steps between re-orthonormalisations; 0
    /// without.
    renormalise: u32,
}

/// The whole kernel's source for a model in a precision, with its
/// tangent code where the job carries tangent bases (`LYAPUNOV`, a
/// constant, so that a map without them compiles none of it).
pub fn kernel_source(job: &ModelJob, precision: Precision) -> String {
    let f64 = precision == Precision::F64;
    let epsilon = if f64 {
        f64::EPSILON
    } else {
        f32::EPSILON as f64
    };
    format!(
        "{}const EPSILON: real = real({epsilon:e});\nconst LYAPUNOV: bool = {};\n{}",
        wgsl::source(job.system, f64),
        job.lyapunov,
        include_str!("../../../shaders/model.wgsl")
    )
}

impl GpuContext {
    /// The compiled kernel of a model (built on first use).
    fn model_pipeline(
        &self,
        job: &ModelJob,
        precision: Precision,
    ) -> Result<Arc<wgpu::ComputePipeline>, BackendError> {
        if precision == Precision::F64 && !self.supports_f64 {
            return Err(BackendError::NoF64(self.info.name.clone()));
        }
        let key = (job.system.hash.clone(), precision, job.lyapunov);
        let mut cache = self
            .model_pipelines
            .lock()
            .map_err(|_| device_error("the pipeline cache", "a thread panicked holding it"))?;
        if let Some(p) = cache.get(&key) {
            return Ok(p.clone());
        }
        let started = Instant::now();
        let scope = ErrorScopes::push(&self.device);
        let module = self
            .device
            .create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("model.wgsl"),
                source: wgpu::ShaderSource::Wgsl(kernel_source(job, precision).into()),
            });
        let pipeline = Arc::new(self.device.create_compute_pipeline(
            &wgpu::ComputePipelineDescriptor {
                label: Some("model"),
                layout: None,
                module: &module,
                entry_point: Some("sweep"),
                compilation_options: Default::default(),
                cache: None,
            },
        ));
        scope.check(&format!(
            "compiling the kernel of the model '{}'",
            job.system.id
        ))?;
        if let Ok(mut s) = self.pipeline_seconds.lock() {
            *s += started.elapsed().as_secs_f64();
        }
        cache.insert(key, pipeline.clone());
        Ok(pipeline)
    }

    /// Integrates every instance of a model's job on this GPU.
    pub fn run_model(
        &self,
        job: &ModelJob,
        progress: &dyn Progress,
    ) -> Result<Vec<ModelOutcome>, BackendError> {
        match job.precision {
            Precision::F32 => self.run_model_in::<f32>(job, progress),
            Precision::F64 => self.run_model_in::<f64>(job, progress),
        }
    }

    fn run_model_in<R: Real>(
        &self,
        job: &ModelJob,
        progress: &dyn Progress,
    ) -> Result<Vec<ModelOutcome>, BackendError> {
        let count = job.params.len();
        if count == 0 {
            return Err(BackendError::NoInstances);
        }
        let most = self.limits.max_compute_workgroups_per_dimension as usize * WORKGROUP as usize;
        if count > most {
            return Err(device_error(
                "sizing a model's dispatch",
                format!("{count} instances; this adapter takes at most {most} in one dispatch"),
            ));
        }
        let pipeline = self.model_pipeline(job, job.precision)?;
        let sys = job.system;
        let (n, np) = (sys.dimension(), sys.params.len().max(1));
        let r = |v: f64| R::from_f64(v);
        let x0 = |i: usize| job.start(i);
        let xs: Vec<R> = (0..count)
            .flat_map(|i| x0(i).iter().map(|&v| r(v)).collect::<Vec<_>>())
            .collect();
        let ps: Vec<R> = (0..count)
            .flat_map(|i| {
                (0..np)
                    .map(|k| r(job.params[i].get(k).copied().unwrap_or(0.0)))
                    .collect::<Vec<_>>()
            })
            .collect();
        let dts: Vec<R> = job.steps.iter().map(|&v| r(v)).collect();
        let tally: Vec<R> = (0..count)
            .flat_map(|i| {
                let side = job.start_side(i);
                let mut t = vec![R::ZERO; TALLY];
                t[4] = r(side as usize as f64);
                t
            })
            .collect();
        let device = &self.device;
        let scope = ErrorScopes::push(device);
        let xs_buf = storage(device, "states", bytemuck::cast_slice(&xs), true);
        let ps_buf = storage(device, "parameters", bytemuck::cast_slice(&ps), false);
        let dts_buf = storage(device, "steps", bytemuck::cast_slice(&dts), false);
        let tally_buf = storage(device, "tally", bytemuck::cast_slice(&tally), true);
        let ring_len = job.period_max as usize + 1;
        let ring = vec![R::ZERO; count * ring_len * n];
        let ring_buf = storage(device, "section points", bytemuck::cast_slice(&ring), true);
        // Each instance's tangent state (`tangents` in the kernel): its
        // basis, its log-growths, its collapsed directions and whether its
        // window has started; one unused value without the spectrum.
        let tangent = n * n + n + 2;
        let tangents: Vec<R> = if job.lyapunov {
            (0..count)
                .flat_map(|i| {
                    let mut v: Vec<R> = job.initial_tangent(i).into_iter().map(r).collect();
                    v.resize(tangent, R::ZERO);
                    v
                })
                .collect()
        } else {
            vec![R::ZERO]
        };
        let tangents_buf = storage(device, "tangents", bytemuck::cast_slice(&tangents), true);
        let total = job.transient_steps + job.window_steps;
        let mut control = Control {
            count: count as u32,
            first: 0,
            steps: STEPS_PER_DISPATCH,
            transient: job.transient_steps.min(u32::MAX as u64) as u32,
            period_steps: job.strobe_every.min(u32::MAX as u64) as u32,
            event_cap: job.event_cap,
            ring: ring_len as u32,
            renormalise: if job.lyapunov {
                job.renormalise_every().min(u32::MAX as u64) as u32
            } else {
                0
            },
        };
        let ctl_buf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("control"),
            contents: bytemuck::bytes_of(&control),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        });
        let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("model"),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: xs_buf.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: ps_buf.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: dts_buf.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: tally_buf.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 4,
                    resource: ctl_buf.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 5,
                    resource: ring_buf.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 6,
                    resource: tangents_buf.as_entire_binding(),
                },
            ],
        });
        scope.check("uploading a model's instances")?;
        progress.begin("integrating", count as u64 * total);
        let groups = (count as u32).div_ceil(WORKGROUP);
        let mut first = 0u64;
        while first < total {
            if progress.cancelled() {
                return Err(BackendError::Cancelled);
            }
            let steps = (total - first).min(STEPS_PER_DISPATCH as u64);
            control.first = first as u32;
            control.steps = steps as u32;
            self.queue
                .write_buffer(&ctl_buf, 0, bytemuck::bytes_of(&control));
            let mut encoder = device.create_command_encoder(&Default::default());
            {
                let mut pass = encoder.begin_compute_pass(&Default::default());
                pass.set_pipeline(&pipeline);
                pass.set_bind_group(0, &bind, &[]);
                pass.dispatch_workgroups(groups, 1, 1);
            }
            self.queue.submit([encoder.finish()]);
            self.wait()?;
            first += steps;
            progress.advance(count as u64 * steps);
        }
        progress.end();
        let xs: Vec<R> = self.read_back(&xs_buf)?;
        let tally: Vec<R> = self.read_back(&tally_buf)?;
        let ring: Vec<R> = self.read_back(&ring_buf)?;
        let tangents: Vec<R> = if job.lyapunov {
            self.read_back(&tangents_buf)?
        } else {
            Vec::new()
        };
        Ok((0..count)
            .map(|i| {
                let t = &tally[i * TALLY..(i + 1) * TALLY];
                let window = job.window_steps as f64 * job.steps[i];
                ModelOutcome {
                    shares: [0, 1, 2].map(|k| t[k].to_f64() / window),
                    switches: t[3].to_f64() as u32,
                    period: {
                        // The ring's points in time order: the oldest is
                        // the next slot to be written.
                        let kept = t[6].to_f64() as usize;
                        let points: Vec<Vec<f64>> = (kept.saturating_sub(ring_len)..kept)
                            .map(|k| {
                                let slot = (i * ring_len + k % ring_len) * n;
                                ring[slot..slot + n].iter().map(|v| v.to_f64()).collect()
                            })
                            .collect();
                        period_of(&points, job.period_max)
                    },
                    diverged: t[5].to_f64() > 0.5,
                    exponents: job.lyapunov.then(|| {
                        let at = &tangents[i * tangent..(i + 1) * tangent];
                        let logs: Vec<f64> =
                            at[n * n..n * n + n].iter().map(|v| v.to_f64()).collect();
                        let mask = at[n * n + n].to_f64() as u32;
                        let collapsed: Vec<bool> = (0..n).map(|k| mask & (1 << k) != 0).collect();
                        exponents_of(&logs, &collapsed, window)
                    }),
                    end: xs[i * n..(i + 1) * n].iter().map(|v| v.to_f64()).collect(),
                }
            })
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::system::System;

    /// The kernel's `Control` has the Rust struct's size and members, read
    /// from the WGSL by naga.
    #[test]
    fn the_control_block_matches_the_kernels() {
        let sys = System::paper();
        let job = ModelJob {
            system: &sys,
            params: vec![sys.defaults()],
            x0: vec![sys.start.clone()],
            steps: vec![0.01],
            transient_steps: 1,
            window_steps: 1,
            strobe_every: 0,
            event_cap: 8,
            period_max: 16,
            lyapunov: false,
            precision: Precision::F32,
        };
        let module =
            wgpu::naga::front::wgsl::parse_str(&kernel_source(&job, Precision::F32)).unwrap();
        let (_, control) = module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some("Control"))
            .expect("the kernel declares Control");
        let wgpu::naga::TypeInner::Struct { members, span } = &control.inner else {
            panic!("Control is a struct");
        };
        assert_eq!(*span as usize, std::mem::size_of::<Control>());
        let names: Vec<&str> = members.iter().filter_map(|m| m.name.as_deref()).collect();
        assert_eq!(
            names,
            [
                "count",
                "first",
                "steps",
                "transient",
                "period_steps",
                "event_cap",
                "ring",
                "renormalise"
            ]
        );
    }
}
