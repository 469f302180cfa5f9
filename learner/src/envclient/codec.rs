//! The proto's tensors, decoded and checked: a worker that sends the wrong dtype or byte
//! count gets a `Protocol` error naming the field, not a panic.

use crate::error::{LearnerError, Result};
use crate::proto;

/// Element types of the proto's Tensor.
fn dtype_size(dtype: i32) -> Option<usize> {
    match proto::DType::try_from(dtype).ok()? {
        proto::DType::DtypeUint8 | proto::DType::DtypeBool => Some(1),
        proto::DType::DtypeFloat32 | proto::DType::DtypeInt32 => Some(4),
        proto::DType::DtypeFloat64 | proto::DType::DtypeInt64 => Some(8),
        proto::DType::DtypeUnspecified => None,
    }
}

pub(super) fn check_tensor(t: &proto::Tensor, dtype: proto::DType, what: &str) -> Result<()> {
    if t.dtype != dtype as i32 {
        return Err(LearnerError::Protocol(format!(
            "{what}: dtype {} where {dtype:?} was expected",
            t.dtype
        )));
    }
    let count: i64 = t.shape.iter().product();
    let size = dtype_size(t.dtype).unwrap_or(0);
    if t.data.len() != count as usize * size {
        return Err(LearnerError::Protocol(format!(
            "{what}: {} bytes for shape {:?}",
            t.data.len(),
            t.shape
        )));
    }
    Ok(())
}

pub fn f32s(t: &proto::Tensor, what: &str) -> Result<Vec<f32>> {
    check_tensor(t, proto::DType::DtypeFloat32, what)?;
    Ok(t.data
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect())
}

pub fn f64s(t: &proto::Tensor, what: &str) -> Result<Vec<f64>> {
    check_tensor(t, proto::DType::DtypeFloat64, what)?;
    Ok(t.data
        .chunks_exact(8)
        .map(|b| f64::from_le_bytes(b.try_into().expect("chunk of 8")))
        .collect())
}

/// Any numeric tensor's elements as float32 (a vector observation may be float64, integer
/// or uint8), checked against `dtype`, the dtype its spec declared.
pub fn as_f32s(t: &proto::Tensor, dtype: proto::DType, what: &str) -> Result<Vec<f32>> {
    check_tensor(t, dtype, what)?;
    let data = &t.data;
    Ok(match dtype {
        proto::DType::DtypeFloat32 => return f32s(t, what),
        proto::DType::DtypeFloat64 => f64s(t, what)?.into_iter().map(|v| v as f32).collect(),
        proto::DType::DtypeUint8 | proto::DType::DtypeBool => {
            data.iter().map(|&b| b as f32).collect()
        }
        proto::DType::DtypeInt32 => data
            .chunks_exact(4)
            .map(|b| i32::from_le_bytes(b.try_into().expect("chunk of 4")) as f32)
            .collect(),
        proto::DType::DtypeInt64 => data
            .chunks_exact(8)
            .map(|b| i64::from_le_bytes(b.try_into().expect("chunk of 8")) as f32)
            .collect(),
        proto::DType::DtypeUnspecified => {
            return Err(LearnerError::Protocol(format!("{what}: unspecified dtype")))
        }
    })
}

pub fn bools(t: &proto::Tensor, what: &str) -> Result<Vec<bool>> {
    check_tensor(t, proto::DType::DtypeBool, what)?;
    Ok(t.data.iter().map(|&b| b != 0).collect())
}

pub fn f32_tensor(values: &[f32], shape: &[i64]) -> proto::Tensor {
    proto::Tensor {
        dtype: proto::DType::DtypeFloat32 as i32,
        shape: shape.to_vec(),
        data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn any_numeric_vector_reads_as_float32() {
        let t = proto::Tensor {
            dtype: proto::DType::DtypeFloat64 as i32,
            shape: vec![2],
            data: [0.5f64, -3.0]
                .iter()
                .flat_map(|v| v.to_le_bytes())
                .collect(),
        };
        assert_eq!(
            as_f32s(&t, proto::DType::DtypeFloat64, "x").unwrap(),
            [0.5, -3.0]
        );
        let ints = proto::Tensor {
            dtype: proto::DType::DtypeInt64 as i32,
            shape: vec![2],
            data: [7i64, -2].iter().flat_map(|v| v.to_le_bytes()).collect(),
        };
        assert_eq!(
            as_f32s(&ints, proto::DType::DtypeInt64, "x").unwrap(),
            [7.0, -2.0]
        );
        // A tensor of another dtype than its spec declared is refused.
        let error = as_f32s(&ints, proto::DType::DtypeInt32, "pos").unwrap_err();
        assert!(error.to_string().contains("pos"), "{error}");
    }

    #[test]
    fn tensors_round_trip_and_bad_ones_are_named() {
        let t = f32_tensor(&[1.5, -2.0, 3.25], &[3]);
        assert_eq!(f32s(&t, "x").unwrap(), [1.5, -2.0, 3.25]);
        let wrong_kind = f64s(&t, "reward").unwrap_err().to_string();
        assert!(
            wrong_kind.contains("reward") && wrong_kind.contains("dtype"),
            "{wrong_kind}"
        );
        let short = proto::Tensor {
            data: t.data[..8].to_vec(),
            ..t
        };
        let error = f32s(&short, "vector").unwrap_err().to_string();
        assert!(
            error.contains("vector") && error.contains("8 bytes"),
            "{error}"
        );
    }
}
