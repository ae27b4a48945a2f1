//! raypack's own WGSL → SPIR-V path, for kernels handed to the driver as SPIR-V through
//! `Features::PASSTHROUGH_SHADERS` ([`TraceConfig::uninit_stack`](crate::TraceConfig::uninit_stack)).
//!
//! What it is for: WGSL zero-initialises every function-scope variable, and naga's SPIR-V
//! writer gives each `OpVariable` an `OpConstantNull` initializer. For the ray stack — an array
//! of 20–30 entries in a private array that the driver places in local memory — that fill is
//! paid by every ray that enters the root, and it was the largest per-ray cost measured on the
//! H100 (each doubling of the stack cost 30–40 % on camera rays, benches/NOTES.md).
//! [`strip_array_initializers`] removes the initializer from the function-scope variables that
//! hold arrays, which the traversal kernels write before they read (an entry is read only below
//! the stack pointer, which starts at 0 and is set explicitly by `stack_init`).
//!
//! Everything else follows what wgpu-hal's Vulkan backend does with the same module: the
//! overrides are resolved by naga's `process_overrides`, runtime checks follow
//! [`TraceConfig::bounds_checks`](crate::TraceConfig::bounds_checks) (`Restrict` for indices and
//! buffers when on — wgpu would leave buffer accesses to `robustBufferAccess2` where the device
//! has it — and nothing plus no loop bounding when off).

use naga::back::spv;

/// How a module is compiled.
#[derive(Clone, Copy, Debug)]
pub(crate) struct SpirvOptions {
    /// naga's index and buffer clamping and its loop bounding (wgpu's runtime checks).
    pub bounds_checks: bool,
    /// Leave function-scope arrays uninitialised ([`strip_array_initializers`]).
    pub uninit_arrays: bool,
}

/// Compiles `source`'s entry point `entry` with its overrides set to `constants`; returns
/// the SPIR-V words and how many initializers were removed.
///
/// `layouts[g]` lists the binding numbers of bind group `g`'s layout: wgpu's Vulkan backend
/// numbers a set's descriptors by their rank in the layout (sorted by binding number), not by
/// the WGSL `@binding`, so a module that bypasses it must be told the same numbering.
pub(crate) fn compile(
    source: &str,
    entry: &str,
    constants: &[(&str, f64)],
    layouts: &[&[u32]],
    opts: SpirvOptions,
) -> Result<(Vec<u32>, usize), String> {
    let module = naga::front::wgsl::parse_str(source).map_err(|e| e.emit_to_string(source))?;
    let mut validator = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    );
    validator
        .subgroup_stages(naga::valid::ShaderStages::COMPUTE)
        .subgroup_operations(naga::valid::SubgroupOperationSet::all());
    let info = validator
        .validate(&module)
        .map_err(|e| e.emit_to_string(source))?;
    let mut pipeline_constants = naga::back::PipelineConstants::default();
    for &(k, v) in constants {
        pipeline_constants.insert(k.to_string(), v);
    }
    let (module, info) = naga::back::pipeline_constants::process_overrides(
        &module,
        &info,
        Some((naga::ShaderStage::Compute, entry)),
        &pipeline_constants,
    )
    .map_err(|e| format!("overrides: {e}"))?;
    let policy = if opts.bounds_checks {
        naga::proc::BoundsCheckPolicy::Restrict
    } else {
        naga::proc::BoundsCheckPolicy::Unchecked
    };
    let mut binding_map = spv::BindingMap::default();
    for (group, bindings) in layouts.iter().enumerate() {
        let mut sorted = bindings.to_vec();
        sorted.sort_unstable();
        for (rank, &binding) in sorted.iter().enumerate() {
            binding_map.insert(
                naga::ResourceBinding {
                    group: group as u32,
                    binding,
                },
                spv::BindingInfo {
                    descriptor_set: group as u32,
                    binding: rank as u32,
                    binding_array_size: None,
                },
            );
        }
    }
    let options = spv::Options {
        // Subgroup operations need SPIR-V 1.3 (Vulkan 1.1).
        lang_version: (1, 6),
        flags: spv::WriterFlags::empty(),
        capabilities: None,
        bounds_check_policies: naga::proc::BoundsCheckPolicies {
            index: policy,
            buffer: policy,
            image_load: policy,
            binding_array: naga::proc::BoundsCheckPolicy::Unchecked,
        },
        // WGSL's rule for workgroup memory, as wgpu applies it.
        zero_initialize_workgroup_memory: spv::ZeroInitializeWorkgroupMemoryMode::Polyfill,
        force_loop_bounding: opts.bounds_checks,
        binding_map,
        // A binding the layouts do not name is an error, not a guess.
        fake_missing_bindings: false,
        ..spv::Options::default()
    };
    let pipeline = spv::PipelineOptions {
        shader_stage: naga::ShaderStage::Compute,
        entry_point: entry.to_string(),
    };
    let mut words = spv::write_vec(&module, &info, &options, Some(&pipeline))
        .map_err(|e| format!("SPIR-V writer: {e}"))?;
    let stripped = if opts.uninit_arrays {
        strip_array_initializers(&mut words)?
    } else {
        0
    };
    Ok((words, stripped))
}

const OP_TYPE_ARRAY: u16 = 28;
const OP_TYPE_STRUCT: u16 = 30;
const OP_TYPE_POINTER: u16 = 32;
const OP_VARIABLE: u16 = 59;
const STORAGE_FUNCTION: u32 = 7;
const HEADER_WORDS: usize = 5;

/// Removes the initializer operand of every `OpVariable` in the Function storage class whose
/// type is an array or a struct with an array member (directly or nested); returns how many.
/// Scalars, vectors and structs of them keep their zero initializers: they live in registers,
/// where the fill costs nothing, and the kernels may rely on it.
pub(crate) fn strip_array_initializers(words: &mut Vec<u32>) -> Result<usize, String> {
    use std::collections::{HashMap, HashSet};
    let insts = instructions(words)?;
    // Which type ids are (or contain) arrays; SPIR-V declares types before their uses.
    let mut has_array: HashSet<u32> = HashSet::new();
    let mut pointee: HashMap<u32, u32> = HashMap::new();
    for &(op, at, len) in &insts {
        let w = &words[at..at + len];
        match op {
            OP_TYPE_ARRAY if len >= 2 => {
                has_array.insert(w[1]);
            }
            OP_TYPE_STRUCT if len >= 2 && w[2..].iter().any(|m| has_array.contains(m)) => {
                has_array.insert(w[1]);
            }
            OP_TYPE_POINTER if len == 4 && w[2] == STORAGE_FUNCTION => {
                pointee.insert(w[1], w[3]);
            }
            _ => {}
        }
    }
    let mut out = Vec::with_capacity(words.len());
    out.extend_from_slice(&words[..HEADER_WORDS]);
    let mut stripped = 0;
    for &(op, at, len) in &insts {
        let w = &words[at..at + len];
        let strip = op == OP_VARIABLE
            && len == 5
            && w[3] == STORAGE_FUNCTION
            && pointee.get(&w[1]).is_some_and(|t| has_array.contains(t));
        if strip {
            out.push((4 << 16) | u32::from(OP_VARIABLE));
            out.extend_from_slice(&w[1..4]);
            stripped += 1;
        } else {
            out.extend_from_slice(w);
        }
    }
    *words = out;
    Ok(stripped)
}

/// `(opcode, first word, word count)` of every instruction after the header.
fn instructions(words: &[u32]) -> Result<Vec<(u16, usize, usize)>, String> {
    if words.len() < HEADER_WORDS || words[0] != 0x0723_0203 {
        return Err("not a SPIR-V module".into());
    }
    let mut v = Vec::new();
    let mut at = HEADER_WORDS;
    while at < words.len() {
        let len = (words[at] >> 16) as usize;
        if len == 0 || at + len > words.len() {
            return Err(format!("malformed SPIR-V instruction at word {at}"));
        }
        v.push(((words[at] & 0xffff) as u16, at, len));
        at += len;
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    const SRC: &str = "
        struct S { a: array<u32, 8>, n: u32 }
        @group(0) @binding(0) var<storage, read_write> out: array<u32>;
        override K: u32 = 1u;
        @compute @workgroup_size(8)
        fn main(@builtin(local_invocation_index) i: u32) {
            var s: S;
            var plain: u32;
            s.n = 0u;
            s.a[i] = i * K;
            out[i] = s.a[i] + plain;
        }";

    fn opts(uninit: bool) -> SpirvOptions {
        SpirvOptions {
            bounds_checks: true,
            uninit_arrays: uninit,
        }
    }

    fn variables(words: &[u32]) -> Vec<usize> {
        instructions(words)
            .expect("valid SPIR-V")
            .into_iter()
            .filter(|&(op, at, _)| op == OP_VARIABLE && words[at + 3] == STORAGE_FUNCTION)
            .map(|(_, _, len)| len)
            .collect()
    }

    #[test]
    fn strips_only_the_array_holding_variable() {
        let (kept, n0) =
            compile(SRC, "main", &[("K", 3.0)], &[&[0]], opts(false)).expect("compiles");
        assert_eq!(n0, 0);
        let mut lens = variables(&kept);
        lens.sort();
        assert_eq!(lens, vec![5, 5], "both variables carry a null initializer");
        let (words, n) =
            compile(SRC, "main", &[("K", 3.0)], &[&[0]], opts(true)).expect("compiles");
        assert_eq!(n, 1);
        let mut lens = variables(&words);
        lens.sort();
        assert_eq!(
            lens,
            vec![4, 5],
            "the struct with the array lost its initializer"
        );
        assert_eq!(words.len(), kept.len() - 1);
        // The rewritten module still parses as SPIR-V instruction by instruction.
        assert!(instructions(&words).is_ok());
    }

    #[test]
    fn rejects_garbage() {
        let mut w = vec![1, 2, 3];
        assert!(strip_array_initializers(&mut w).is_err());
        let mut w = vec![0x0723_0203, 0, 0, 10, 0, 0x0005_0000];
        assert!(strip_array_initializers(&mut w).is_err());
    }
}
