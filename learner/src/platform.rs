//! What this machine is and can do, read at run time (machines of one pool differ: AMD
//! without AMX, Intel Sapphire Rapids with it): the CPU's name, whether it has AMX, and the
//! number format the networks compute in, chosen from that.

use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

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
