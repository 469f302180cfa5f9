//! What this machine is and can do, read at run time (machines of one pool differ: AMD
//! without AMX, Intel Sapphire Rapids with it): the CPU's name, whether it has AMX, and the
//! number format the networks compute in, chosen from that; and how the C allocator that
//! libtorch's CPU tensors come from keeps the memory they free.

use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

use crate::error::{LearnerError, Result};

/// The environment variable that chooses [`FreedMemory`]: `retain` (the default) or `system`.
pub const FREED_MEMORY_VAR: &str = "VACM_MALLOC";

/// What glibc's malloc does with the memory a freed tensor held.
///
/// An update allocates and frees the same few-MB activations hundreds of times. With
/// glibc's own thresholds, freed blocks go back to the kernel (trimmed, or unmapped) and the
/// next update faults every page in again, zeroed: a SAC run on the valve task took ~4,700
/// minor page faults per update and spent a fifth of its CPU time in the kernel
/// (docs/experiments.md, "the allocator").
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FreedMemory {
    /// Keep freed memory in the process for the next allocation: blocks up to
    /// [`RETAIN_MMAP_THRESHOLD`] come from the heap, which is never trimmed. The resident
    /// size then stays at its peak instead of falling between updates.
    Retain,
    /// glibc's own thresholds (or whatever `GLIBC_TUNABLES` sets), untouched.
    System,
}

/// Blocks below this come from the heap (glibc's largest allowed value on 64-bit).
pub const RETAIN_MMAP_THRESHOLD: i32 = 32 << 20;
/// Heap growth asks the kernel for this much beyond the request, so fewer `brk` calls.
pub const RETAIN_TOP_PAD: i32 = 64 << 20;

impl FreedMemory {
    /// The setting `VACM_MALLOC`'s VALUE names (unset: [`FreedMemory::Retain`]).
    pub fn parse(value: Option<&str>) -> Result<Self> {
        match value.map(str::trim) {
            None | Some("") | Some("retain") => Ok(Self::Retain),
            Some("system") => Ok(Self::System),
            Some(other) => Err(LearnerError::Config(format!(
                "{FREED_MEMORY_VAR}={other}: expected `retain` or `system`"
            ))),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Retain => "retain",
            Self::System => "system",
        }
    }

    /// This process's setting, read from `VACM_MALLOC` and applied once (the first call);
    /// later calls return what the first applied. Call it before the first tensor.
    pub fn apply_from_env() -> Result<Self> {
        static APPLIED: std::sync::OnceLock<FreedMemory> = std::sync::OnceLock::new();
        if let Some(applied) = APPLIED.get() {
            return Ok(*applied);
        }
        let setting = Self::parse(std::env::var(FREED_MEMORY_VAR).ok().as_deref())?;
        Ok(*APPLIED.get_or_init(|| {
            setting.apply();
            setting
        }))
    }

    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    fn apply(self) {
        if self == Self::Retain {
            // SAFETY: mallopt only sets malloc's parameters, under its own lock. Setting
            // one also turns off glibc's dynamic thresholds, which is the point.
            unsafe {
                libc::mallopt(libc::M_MMAP_THRESHOLD, RETAIN_MMAP_THRESHOLD);
                libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
                libc::mallopt(libc::M_TOP_PAD, RETAIN_TOP_PAD);
            }
        }
    }

    /// Other C libraries have their own allocators, and nothing here tunes them.
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    fn apply(self) {}
}

/// The CPU's model name (/proc/cpuinfo), or "unknown".
pub fn cpu_name() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|info| {
            info.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, name)| name.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

/// Whether the CPU has AMX with bfloat16 (read from its flags at run time, once: every
/// network built asks, through `Precision::resolve`).
pub fn has_amx_bf16() -> bool {
    static AMX: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *AMX.get_or_init(|| {
        std::fs::read_to_string("/proc/cpuinfo").is_ok_and(|info| {
            info.lines()
                .filter(|l| l.starts_with("flags"))
                .any(|l| l.split_whitespace().any(|f| f == "amx_bf16"))
        })
    })
}

/// The number format of the networks' matmuls and convolutions. The weights, their
/// gradients and the optimiser stay float32 either way ("master weights"); in bfloat16 each
/// layer casts its input and weights on the way in and the result keeps bfloat16 until the
/// layer's caller casts it back, which autograd follows in both directions.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// bfloat16 where the CPU has AMX (its `amx_bf16` flag), float32 elsewhere: without
    /// AMX, bfloat16 runs emulated and several times slower than float32.
    #[default]
    Auto,
    Float32,
    Bfloat16,
}

impl Precision {
    /// `Auto` decided for this machine; the others as they are.
    pub fn resolve(self, device: tch::Device) -> Self {
        match self {
            Precision::Auto if device == tch::Device::Cpu && has_amx_bf16() => Precision::Bfloat16,
            Precision::Auto => Precision::Float32,
            other => other,
        }
    }

    /// The kind the matmuls compute in (`Auto` must be resolved first: it counts as float32).
    pub fn kind(self) -> Kind {
        match self {
            Precision::Bfloat16 => Kind::BFloat16,
            _ => Kind::Float,
        }
    }

    /// `x` in the compute kind (a no-op in float32).
    pub fn cast(self, x: &Tensor) -> Tensor {
        if x.kind() == self.kind() {
            x.shallow_clone()
        } else {
            x.to_kind(self.kind())
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Precision::Auto => "auto",
            Precision::Float32 => "float32",
            Precision::Bfloat16 => "bfloat16",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_allocator_setting_is_read_from_its_variable() {
        assert_eq!(FreedMemory::parse(None).unwrap(), FreedMemory::Retain);
        assert_eq!(FreedMemory::parse(Some("")).unwrap(), FreedMemory::Retain);
        assert_eq!(
            FreedMemory::parse(Some("retain")).unwrap(),
            FreedMemory::Retain
        );
        assert_eq!(
            FreedMemory::parse(Some(" system ")).unwrap(),
            FreedMemory::System
        );
        let error = FreedMemory::parse(Some("jemalloc"))
            .unwrap_err()
            .to_string();
        assert!(error.contains("VACM_MALLOC=jemalloc"), "{error}");
    }
}
